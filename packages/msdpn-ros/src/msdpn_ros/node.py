"""The ROS 1 node: image + CameraInfo + LaserScan in, ``~depth``, ``~camera_info``, ``~preview`` out.

Subscribers only decode and pair (:mod:`msdpn_ros.pairing`); the model runs in the node's main
thread on the pair in the one-slot queue, so the newest pair is always the next one predicted
and stale ones are dropped and counted. The model is msdpn-bench's streaming prediction API
(:func:`~msdpn_bench.predict.load_predictor`, :meth:`~msdpn_bench.predict.Predictor.predict_frame`),
the one ``msdpn-bench predict --bag`` runs, eager PyTorch or ONNX. Every topic is subscribed as ``rospy.AnyMsg`` and its
type checked against what the node accepts before it is deserialised: a topic of another type
is a one-line error, whether the master lists it at start-up or it appears later. Each output
carries the source image's stamp and ``frame_id``.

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
from msdpn_data.ros.messages import decode_color, decode_scan, ros1_type, stamp_ns
from rospy.msg import AnyMsg
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, LaserScan
from std_msgs.msg import Header

from msdpn_ros.calibration import FileRig, NotYet, TfRig
from msdpn_ros.messages import CAMERA_INFO_TYPES, IMAGE_TYPES, SCAN_TYPES, ros1_fields
from msdpn_ros.pairing import LatestPair, Pair, PairCounts, StampPairer
from msdpn_ros.settings import NodeError, NodeSettings, resolve

#: ROS 1 type name -> message class, for what the node deserialises.
MESSAGE_CLASSES = {"sensor_msgs/Image": Image, "sensor_msgs/CompressedImage": CompressedImage,
                   "sensor_msgs/LaserScan": LaserScan, "sensor_msgs/CameraInfo": CameraInfo}
#: Seconds between two log lines about the same thing (stale pairs, waiting for calibration).
LOG_EVERY = 5.0
#: Bytes rospy may buffer per image connection: a few 1080p frames, so none waits on the socket.
IMAGE_BUFFER = 1 << 25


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
        self.failure: MsdpnError | None = None
        self._lock = threading.Lock()
        self._logged = {"stale": 0, "unpaired": 0}
        s = settings
        if s.rig is not None:
            self.rig_source: FileRig | TfRig = FileRig(s.rig, s.image_topic, s.scan_topic)
        else:
            self._tf = tf2_ros.Buffer()
            self._tf_listener = tf2_ros.TransformListener(self._tf)
            self.rig_source = TfRig(self._lookup, s.base_frame, s.image_topic, s.camera_info_topic,
                                    rospy.logwarn)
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
        msg = MESSAGE_CLASSES[typ]().deserialize(raw._buff)
        role = self.topics[topic][0]
        with self._lock:
            if role == "camera_info":
                self.rig_source.camera_info = msg  # type: ignore[union-attr]
                return
            stamp = stamp_ns(msg) * 1e-9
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
            except MsdpnError as exc:
                self.fail(exc)
        return self.failure

    def process(self, pair: Pair, index: int) -> None:
        """Predict one pair and publish its depth, camera info and preview.

        Args:
            pair: the image and its scan.
            index: the frame's number since the node started.
        """
        s = self.settings
        image = pair.image
        rgb = decode_color(image, s.image_topic)
        scan = decode_scan(pair.scan, s.scan_topic)
        rig = self.rig_source.rig_for(rgb.shape[:2], image.header.frame_id, scan, pair.scan.header.frame_id)
        out = self.predictor.predict_frame(RigFrame(
            rgb=rgb, scan=scan, rig=rig, stamp=pair.image_stamp, stamp_ns=stamp_ns(image),
            frame_id=image.header.frame_id, index=index, name=self.rig_source.name))
        # the messages predict --bag writes; the preview on the training depth range
        for m in ro.output_messages(out, self.predictor.depth_range, with_preview=ro.PREVIEW_TOPIC in self.publishers):
            # a header each: rospy sets its seq
            header = Header(stamp=rospy.Time(*divmod(m.stamp_ns, 1_000_000_000)), frame_id=m.frame_id)
            message = MESSAGE_CLASSES[ros1_type(m.msgtype)](header=header, **ros1_fields(m.fields))
            self.publishers[m.topic].publish(message)
            if m.topic == ro.DEPTH_TOPIC:
                self.counts.published += 1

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



def run(flags: dict[str, Any], argv: list[str]) -> MsdpnError | None:
    """Start the node (``argv`` may hold ROS remappings and ``_name:=value`` parameters), run it
    until shutdown, print the counts; returns the failure that stopped it, if any.

    Args:
        flags: the command line's flags by parameter name (``None``: not given).
        argv: the whole command line, as rospy reads it.
    """
    rospy.init_node("msdpn_ros", argv=argv)
    try:
        settings = resolve(flags, lambda name: rospy.get_param("~" + name, None))
        predictor = load_predictor(settings.checkpoint, settings.onnx, device=settings.device)
        node = DepthNode(settings, predictor)
        h, w = predictor.config.size
        rospy.loginfo(f"msdpn-ros: {predictor.source} ({predictor.backend} on {predictor.runs_on}) at {h}x{w}; "
                      f"{settings.image_topic} + "
                      f"{settings.scan_topic} (slop {settings.slop:g} s), rig from {node.rig_source.name}; "
                      f"publishing {rospy.resolve_name('~depth')}")
        failure = node.spin()
        print(f"msdpn-ros: {node.counts.summary()}", flush=True)
        return failure
    finally:
        rospy.signal_shutdown("msdpn-ros stopped")
