"""Depth from a trained model: one frame, or a stream of frames (a recording, a live robot).

The streaming API (docs/predict-export.md), which ``msdpn-bench predict --bag/--store`` and the
``msdpn-ros`` node both use::

    predictor = load_predictor(checkpoint=path)        # or onnx=path; device="cpu"|"cuda"|"auto"
    for out in predictor.predict_stream(frames):       # frames: any iterable of RigFrame
        out.depth, out.camera, out.timings             # (h, w) float32 m, its camera, seconds
    one = predictor.predict_frame(frame)               # the same for one frame

Every frame is rendered exactly as training and evaluation render it, by the same
:class:`~msdpn_data.render.FrameRenderer` (crop, resize, proj-d, ref-d) the views use, so a
robot's frame meets the model in the geometry it was trained on. Every beam is kept (no scan
dropout). The prediction is at the model's input size, in the camera of the rendered sample.
The eager PyTorch model and an ONNX file of ``msdpn-bench export`` (run with onnxruntime,
:mod:`msdpn_bench.predict.onnx_runtime`) are the same :class:`Predictor`; their depths agree within the
export's own check (:data:`msdpn_bench.export.TOLERANCE`).

Single-frame ``msdpn-bench predict`` writes (docs/predict-export.md):

- ``depth_mm.png``: uint16 millimetres, 0 = no value, clipped at 65535 (65.535 m);
- ``depth_m.npy``: ``(H, W)`` float32 metres;
- ``preview.png``: RGB | laser scan | prediction | ground truth (when known), like the paper's Figs. 8 and 9;
- ``prediction.json``: model, input method, size, the sample camera's intrinsics, units.
"""

from msdpn_bench.predict.predictor import (
    OUTPUTS,
    DepthFrame,
    PredictError,
    Predictor,
    RigFrame,
    Sample,
    check_frame_source,
    check_weights_source,
    depth_to_png16,
    load_predictor,
    native_size,
    predict_depth,
    predict_sample,
    predictor_from_checkpoint,
    predictor_from_weights,
    preview,
    resolve_device,
    sample_from_files,
    sample_from_store,
    write_outputs,
)

__all__ = [
    "OUTPUTS", "DepthFrame", "PredictError", "Predictor", "RigFrame", "Sample", "check_frame_source",
    "check_weights_source", "depth_to_png16", "load_predictor", "native_size", "predict_depth",
    "predict_sample", "predictor_from_checkpoint", "predictor_from_weights", "preview", "resolve_device",
    "sample_from_files", "sample_from_store", "write_outputs",
]
