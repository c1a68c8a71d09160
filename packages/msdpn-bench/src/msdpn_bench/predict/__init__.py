"""Depth from a trained model: one frame, or a stream of frames (a recording, a live robot).

The streaming API (docs/predict-export.md), which ``msdpn-bench predict`` (one frame, or
``--bag``/``--store`` many) and the ``msdpn-ros`` node all use::

    predictor = load_predictor(checkpoint=path)        # or onnx=path; device="cpu"|"cuda"|"auto"
    for out in predictor.predict_stream(frames):       # frames: any iterable of RigFrame
        out.depth, out.camera, out.timings             # (h, w) float32 m, its camera, seconds
    one = predictor.predict_frame(frame)               # the same for one frame

Every frame is rendered exactly as training and evaluation render it, by the same
:class:`~msdpn_data.render.FrameRenderer` (crop, resize, proj-d, ref-d) the views use, so a
robot's frame meets the model in the geometry it was trained on. Every beam is kept (no scan
dropout). The prediction is at the model's input size, in the camera of the rendered sample;
``out.at("camera")`` gives it at the input camera's size, aligned to its image (the crop and
resize undone), as ``predict`` writes and the node publishes it by default.
The eager PyTorch model and an ONNX file of ``msdpn-bench export`` (run with onnxruntime,
:mod:`msdpn_bench.predict.onnx_runtime`) are the same :class:`Predictor`; their depths agree within the
export's own check (:data:`msdpn_bench.export.TOLERANCE`).

The modules: :mod:`~msdpn_bench.predict.frames` (``RigFrame``, ``DepthFrame``),
:mod:`~msdpn_bench.predict.predictor` (``Predictor``), :mod:`~msdpn_bench.predict.loading`
(``load_predictor`` and the other ways to make one), :mod:`~msdpn_bench.predict.sources` (files,
a store, a recording), :mod:`~msdpn_bench.predict.outputs` (single-frame files, the preview),
:mod:`~msdpn_bench.predict.writers` and :mod:`~msdpn_bench.predict.run` (many frames).
"""

from msdpn_bench.predict.frames import DepthFrame, PredictError, RigFrame
from msdpn_bench.predict.loading import load_predictor
from msdpn_bench.predict.outputs import preview
from msdpn_bench.predict.predictor import Predictor

__all__ = ["DepthFrame", "PredictError", "Predictor", "RigFrame", "load_predictor", "preview"]
