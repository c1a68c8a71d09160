"""Synthetic camera + 2D LiDAR data, ray-cast in numpy from procedural scenes (docs/datasets/synthetic.md).

Where things live: ``scenes`` (the indoor and street families), ``builder`` (primitives,
materials, free space), ``trajectory`` (rig paths), ``raycast`` (vectorised ray casting),
``shading`` (textures, lights, camera response), ``sensor_noise`` (optional RealSense-like
depth), ``rig`` (the RealSense-like camera and UST-20LX-like laser), ``generate`` (config, split
plan, rendering, writing the store) and ``command`` (``msdpn-data synth``).
"""

from msdpn_data.synthetic.generate import (
    GENERATOR_VERSION,
    SynthConfig,
    SynthConfigError,
    write_synthetic,
)

__all__ = ["GENERATOR_VERSION", "SynthConfig", "SynthConfigError", "write_synthetic"]
