"""The chirp simulator: IF signal of point scatterers, noise, int16 ADC, scenes, a human body.

- :mod:`~fmcw.simulate.signal`: :func:`simulate_frame` (int16 ADC frame),
  :func:`if_signal` (noise-free complex IF), exact and fast modes.
- :mod:`~fmcw.simulate.radar_equation`: radar equation, antenna element
  pattern, the front end (:class:`Frontend`: TX power, noise figure, IF
  gain, ADC scale, channel errors, IQ imbalance, DC offset, leakage).
- :mod:`~fmcw.simulate.scatterers`: :class:`Scatterer`, :func:`point_target`.
- :mod:`~fmcw.simulate.human`: a Kinect-25 skeleton that walks, swings its
  arms or stands, with body-surface scatterers.
- :mod:`~fmcw.simulate.scene`: people, clutter and several radars.
- :mod:`~fmcw.simulate.sidecar`: the JSON written beside simulated captures.
- :mod:`~fmcw.simulate.run`: :func:`run_simulation`, a recording session of a
  scene written into a folder (what ``fmcw simulate`` does).

Nothing here imports torch.
"""

from .human import ArmSwing, BodyShape, Person, Stand, Walk, WalkStop, random_person
from .radar_equation import AntennaPattern, Frontend, received_power_w, thermal_noise_power_w
from .run import CAPTURE_NAMES, run_simulation
from .scene import CROWD_MAX_PEOPLE, SCENES, Radar, Scene, SceneSimulator, crowd_people, make_scene, paper_radars, room_clutter
from .scatterers import Scatterer, point_target, spherical_to_xyz
from .signal import (MODES, RadarGeometry, effective_slope_hz_per_s, frame_start_s, if_signal, radar_geometry,
                     rng_for_frame, sample_times_s, simulate_frame, static_if_signal, to_adc)

__all__ = [
    "simulate_frame",
    "if_signal",
    "static_if_signal",
    "to_adc",
    "MODES",
    "Scatterer",
    "point_target",
    "spherical_to_xyz",
    "Frontend",
    "AntennaPattern",
    "received_power_w",
    "thermal_noise_power_w",
    "RadarGeometry",
    "radar_geometry",
    "frame_start_s",
    "sample_times_s",
    "effective_slope_hz_per_s",
    "rng_for_frame",
    "Person",
    "BodyShape",
    "Walk",
    "ArmSwing",
    "Stand",
    "WalkStop",
    "random_person",
    "Radar",
    "Scene",
    "SceneSimulator",
    "SCENES",
    "make_scene",
    "crowd_people",
    "CROWD_MAX_PEOPLE",
    "paper_radars",
    "room_clutter",
    "run_simulation",
    "CAPTURE_NAMES",
]
