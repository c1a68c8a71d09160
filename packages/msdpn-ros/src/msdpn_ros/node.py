"""The ROS 1 node: image + CameraInfo + LaserScan in, ``~depth``, ``~camera_info``, ``~preview`` out.

Subscribers only decode and pair (:mod:`msdpn_ros.pairing`); the model runs in the node's main
thread on the pair in the one-slot queue, so the newest pair is always the next one predicted
and stale ones are dropped and counted. The model is msdpn-bench's streaming prediction API
(:func:`~msdpn_bench.predict.load_predictor`, :meth:`~msdpn_bench.predict.Predictor.predict_frame`),
the one ``msdpn-bench predict --bag`` runs, eager PyTorch or ONNX. Every topic is subscribed as ``rospy.AnyMsg`` and its
type checked against what the node accepts before it is deserialised: a topic of another type
is a one-line error, whether the master lists it at start-up or it appears later. Each output
carries the source image's stamp and ``frame_id``.

A configuration error (a topic of the wrong type, a model that cannot run on the device on its
first frame) stops the node; a bad message does not: its frame is skipped, counted by reason
and logged (:mod:`msdpn_ros.health`), and the node goes on with the next, unless
``--max-failures N`` frames in a row failed. Its health is published on ``/diagnostics`` at
about 1 Hz, where ROS's ``diagnostic_msgs`` is installed.

This module imports rospy: load it after :func:`msdpn_ros.system.missing_ros` found ROS.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import rospy
import tf2_ros
from msdpn_bench.predict import Predictor, RigFrame, load_predictor
from msdpn_bench.predict import ros_messages as ro
from msdpn_core.errors import MsdpnError
from msdpn_data.ros.messages import decode_color, decode_scan, image_size, ros1_type, stamp_ns
from rospy.msg import AnyMsg
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, LaserScan
from std_msgs.msg import Header

from msdpn_ros.calibration import FileRig, NotYet, TfRig, no_returns
from msdpn_ros.health import Health, Skipped, skipped
from msdpn_ros.messages import CAMERA_INFO_TYPES, IMAGE_TYPES, SCAN_TYPES, ros1_fields
from msdpn_ros.pairing import LatestPair, Pair, PairCounts, StampPairer
from msdpn_ros.settings import NodeError, NodeSettings

#: ROS 1 type name -> message class, for what the node deserialises.
MESSAGE_CLASSES = {"sensor_msgs/Image": Image, "sensor_msgs/CompressedImage": CompressedImage,
                   "sensor_msgs/LaserScan": LaserScan, "sensor_msgs/CameraInfo": CameraInfo}
#: Seconds between two log lines about the same thing (stale pairs, waiting for calibration).
LOG_EVERY = 5.0
#: Bytes rospy may buffer per image connection: a few 1080p frames, so none waits on the socket.
IMAGE_BUFFER = 1 << 25
#: Seconds between two ``/diagnostics`` messages.
DIAGNOSTICS_PERIOD = 1.0


class DepthNode:
    """The node's subscribers, queue, model and publishers.

    Args:
        settings: the resolved parameters.
        predictor: the loaded model (:func:`msdpn_bench.predict.load_predictor`).
    """

    def __init__(self, settings: NodeSettings, predictor: Predictor) -> None:
        self.settings = settings
        self.predictor = predictor
        self.counts = PairCounts()
        self.pairer = StampPairer(settings.slop, self.counts)
        self.queue = LatestPair(self.counts)
        self.health = Health(self.counts)
        self.failure: MsdpnError | None = None
        self._lock = threading.Lock()
        self._logged = {"stale": 0, "unpaired": 0}
        self._newest: dict[str, float] = {}  # topic -> the newest stamp seen, seconds
        self._ran = False  # the model has run once: a failure of it is then one frame's
        s = settings
        if s.rig is not None:
            self.rig_source: FileRig | TfRig = FileRig(s.rig, s.image_topic, s.scan_topic)
        else:
            self._tf = tf2_ros.Buffer()
            self._tf_listener = tf2_ros.TransformListener(self._tf)
            self.rig_source = TfRig(self._lookup, s.base_frame, s.image_topic, s.camera_info_topic,
                                    rospy.logwarn, s.scan_topic)
        # by resolved name, as the master lists topics ("scan" is "/scan" in the root namespace)
        self.topics = {rospy.resolve_name(s.image_topic): ("image", IMAGE_TYPES, "--image-topic"),
                       rospy.resolve_name(s.scan_topic): ("scan", SCAN_TYPES, "--scan-topic")}
        if s.rig is None:
            self.topics[rospy.resolve_name(s.camera_info_topic)] = ("camera_info", CAMERA_INFO_TYPES,
                                                                    "--camera-info-topic")
        self.check_listed_types(rospy.get_published_topics())
        # by the topic predict --bag writes the same message on
        self.publishers = {ro.DEPTH_TOPIC: rospy.Publisher("~depth", Image, queue_size=2),
                           ro.CAMERA_INFO_TOPIC: rospy.Publisher("~camera_info", CameraInfo, queue_size=2)}
        if s.preview:
            self.publishers[ro.PREVIEW_TOPIC] = rospy.Publisher("~preview", CompressedImage, queue_size=2)
        # no queue limit: rospy would drop the oldest messages unseen and uncounted; the callbacks
        # only decode and pair, and the pairing and the queue bound what is kept
        self._subscribers = [
            rospy.Subscriber(topic, AnyMsg, self._on_message, callback_args=topic, queue_size=None,
                             buff_size=IMAGE_BUFFER if role == "image" else 1 << 20, tcp_nodelay=True)
            for topic, (role, _, _) in self.topics.items()]
        self._diagnostics = _diagnostics_publisher()
        if self._diagnostics is not None:
            self._timer = rospy.Timer(rospy.Duration(DIAGNOSTICS_PERIOD), self._publish_health)

    def check_listed_types(self, published: list[list[str]]) -> None:
        """A topic the master lists with a type the node does not take is an error now, before
        any message arrives.

        Args:
            published: ``[topic, type]`` pairs, as ``rospy.get_published_topics()`` gives them.
        """
        for topic, typ in published:
            if topic in self.topics:
                self._check_type(topic, typ)

    def _check_type(self, topic: str, typ: str) -> None:
        _, types, flag = self.topics[topic]
        if typ not in types:
            raise NodeError(f"{topic} is a {typ} topic; msdpn-ros takes {' or '.join(types)} there ({flag})")

    def _lookup(self, target: str, source: str) -> Any:
        try:
            return self._tf.lookup_transform(target, source, rospy.Time(0))
        except tf2_ros.TransformException:
            return None

    # ---- subscribers (rospy's threads) ------------------------------------------------------
    def _on_message(self, raw: AnyMsg, topic: str) -> None:
        typ = raw._connection_header["type"]
        try:
            self._check_type(topic, typ)
        except NodeError as exc:
            self.fail(exc)
            return
        try:
            self._add(MESSAGE_CLASSES[typ]().deserialize(raw._buff), topic)
        except Exception as exc:  # a bad message: skipped, and the node goes on
            self._skip(skipped(exc, topic))

    def _add(self, msg: Any, topic: str) -> None:
        role = self.topics[topic][0]
        with self._lock:
            if role == "camera_info":
                self.rig_source.camera_info = msg  # type: ignore[union-attr]
                return
            stamp = stamp_ns(msg) * 1e-9
            newest = self._newest.get(topic, stamp)
            if stamp < newest:  # pairing takes each topic in stamp order
                raise Skipped("stamp backwards", topic, f"stamp {stamp:.6f} is {newest - stamp:.6f} s before "
                              f"the newest one's, {newest:.6f}")
            self._newest[topic] = stamp
            if role == "image":
                pair = self.pairer.add_image(stamp, msg)
                pairs = [pair] if pair is not None else []
            else:
                pairs = self.pairer.add_scan(stamp, msg)
            for pair in pairs:
                self.queue.put(pair)

    def fail(self, exc: MsdpnError) -> None:
        """Stop the node with ``exc`` (the first failure wins).

        Args:
            exc: what went wrong, said in one line.
        """
        if self.failure is None:
            self.failure = exc

    def _skip(self, failure: Skipped) -> None:
        """Count a skipped frame and log it (at most every few seconds per reason); stop the
        node after ``--max-failures`` in a row."""
        line = self.health.skip(failure)
        if line is not None:
            rospy.logwarn(line)
        n = self.settings.max_failures
        if n is not None and self.health.in_a_row >= n:
            self.fail(NodeError(f"{n} frames in a row failed (--max-failures {n}); the last: {failure}"))

    # ---- the model (the main thread) ---------------------------------------------------------
    def spin(self, stop: Callable[[], bool] = rospy.is_shutdown) -> MsdpnError | None:
        """Predict the newest pair, again and again, until ``stop()`` or a failure; returns the
        failure (``None`` after a shutdown).

        Args:
            stop: whether to stop (rospy's shutdown by default).
        """
        index = 0
        while not stop() and self.failure is None:
            pair = self.queue.take(timeout=0.1)
            self._log_counts()
            if pair is None:
                continue
            try:
                self.process(pair, index)
                index += 1
            except NotYet as wait:
                self.counts.uncalibrated += 1
                rospy.logwarn_throttle(LOG_EVERY, f"waiting: {wait}")
            except NodeError as exc:
                self.fail(exc)
            except Exception as exc:  # a bad frame (ours, or numpy's, OpenCV's, torch's): skipped
                self._skip(skipped(exc, self.settings.image_topic))
        return self.failure

    def process(self, pair: Pair, index: int) -> None:
        """Predict one pair and publish its depth, camera info and preview.

        Args:
            pair: the image and its scan.
            index: the frame's number since the node started.
        """
        s = self.settings
        image = pair.image
        size = _using(s.image_topic, image_size, image, s.image_topic)  # from its header: checked before decoding
        scan = _using(s.scan_topic, self._scan, pair.scan)
        rig = self.rig_source.rig_for(size, image.header.frame_id, scan, pair.scan.header.frame_id)
        rgb = _using(s.image_topic, decode_color, image, s.image_topic, size)
        frame = RigFrame(rgb=rgb, scan=scan, rig=rig, stamp=pair.image_stamp, stamp_ns=stamp_ns(image),
                         frame_id=image.header.frame_id, index=index, name=self.rig_source.name)
        try:
            out = self.predictor.predict_frame(frame)
        except Exception as exc:
            if self._ran:  # it ran before: this frame's failure
                raise
            raise NodeError(f"the model cannot run on {self.predictor.runs_on}: {type(exc).__name__}: {exc}") from exc
        self._ran = True
        # the messages predict --bag writes; the preview on the training depth range
        for m in ro.output_messages(out, self.predictor.depth_range, with_preview=ro.PREVIEW_TOPIC in self.publishers,
                                    output_size=s.output_size):
            # a header each: rospy sets its seq
            header = Header(stamp=rospy.Time(*divmod(m.stamp_ns, 1_000_000_000)), frame_id=m.frame_id)
            message = MESSAGE_CLASSES[ros1_type(m.msgtype)](header=header, **ros1_fields(m.fields))
            self.publishers[m.topic].publish(message)
            if m.topic == ro.DEPTH_TOPIC:
                self.counts.published += 1
        self.health.published(rospy.Time.now().to_sec() - pair.image_stamp)

    def _scan(self, msg: Any) -> Any:
        """The scan of a message; one without any beam is a scan with no returns, of the rig's
        laser (:func:`~msdpn_ros.calibration.no_returns`)."""
        if len(msg.ranges):
            return decode_scan(msg, self.settings.scan_topic)
        laser = self.rig_source.laser
        if laser is None:
            raise NotYet(f"no {self.settings.scan_topic} scan with beams yet: the laser's layout is not known")
        return no_returns(laser)

    def _publish_health(self, _event: Any = None) -> None:
        """One ``diagnostic_msgs/DiagnosticArray`` of the node's status (:meth:`Health.status`)."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        level, message, values = self.health.status()
        status = DiagnosticStatus(level=level, name=f"{rospy.get_name()}: depth", message=message,
                                  hardware_id=self.settings.image_topic,
                                  values=[KeyValue(key=k, value=v) for k, v in values])
        self._diagnostics.publish(DiagnosticArray(header=Header(stamp=rospy.Time.now()), status=[status]))

    def _log_counts(self) -> None:
        c = self.counts
        if c.stale > self._logged["stale"]:
            self._logged["stale"] = c.stale
            rospy.loginfo_throttle(LOG_EVERY, f"dropped {c.stale} stale pairs so far (the latest pair wins; "
                                   f"last dropped image stamp {c.last_stale:.6f})")
        if c.unpaired > self._logged["unpaired"]:
            self._logged["unpaired"] = c.unpaired
            rospy.logwarn_throttle(LOG_EVERY, f"{c.unpaired} images so far had no {self.settings.scan_topic} scan "
                                   f"within {self.settings.slop:g} s of their stamp (--slop)")


def _using(topic: str, decode: Callable[..., Any], *args: Any) -> Any:
    """``decode(*args)``; what it raises (but the node's own outcomes) as the frame's
    :class:`~msdpn_ros.health.Skipped`, naming ``topic``."""
    try:
        return decode(*args)
    except (NotYet, NodeError, Skipped):
        raise
    except Exception as exc:
        raise skipped(exc, topic) from None


def _diagnostics_publisher() -> Any:
    """The ``/diagnostics`` publisher, or ``None`` (said once) where diagnostic_msgs is not installed."""
    try:
        from diagnostic_msgs.msg import DiagnosticArray
    except ImportError as exc:
        rospy.logwarn(f"msdpn-ros publishes no /diagnostics: diagnostic_msgs does not import ({exc}); "
                      f"apt-get install python3-diagnostic-msgs")
        return None
    return rospy.Publisher("/diagnostics", DiagnosticArray, queue_size=2)


def run(settings: NodeSettings) -> MsdpnError | None:
    """Run the node :func:`msdpn_ros.startup.start` started, with its settings, until shutdown;
    print the counts; returns the failure that stopped it, if any."""
    try:
        predictor = load_predictor(settings.checkpoint, settings.onnx, device=settings.device,
                                   precision=settings.precision, log=rospy.loginfo)
        node = DepthNode(settings, predictor)
        h, w = predictor.config.size
        size = "the camera's size" if settings.output_size == "camera" else f"the model's size, {h}x{w}"
        rospy.loginfo(f"msdpn-ros: {predictor.source} ({predictor.backend} on {predictor.runs_on}, precision "
                      f"{predictor.precision}) at {h}x{w}; "
                      f"{settings.image_topic} + "
                      f"{settings.scan_topic} (slop {settings.slop:g} s), rig from {node.rig_source.name}; "
                      f"publishing {rospy.resolve_name('~depth')} at {size}")
        failure = node.spin()
        print(f"msdpn-ros: {node.counts.summary()}, {node.health.summary()}", flush=True)
        return failure
    finally:
        rospy.signal_shutdown("msdpn-ros stopped")
