"""Paper 003, "Teach me to Tango: Fidelity Estimation of Visual Odometry Systems for Robust
Navigation": the simulated Tango twin, its visual odometry, error-rate labels, and the
classical features and regressors of the baseline (notebook 01).

Public names:

- twin (:mod:`.twin`, :mod:`.flights`): ``TwinConfig``, ``tango_room``, ``simulate_flight``,
  ``write_flight``, ``generate_twin``, ``ensure_twin``, ``flight_dirs``, ``full_config``,
  ``plan_waypoints``,
  ``sample_flight``, ``imu_measurements``, ``Flight``.
- TUM RGB-D layout (:mod:`.tum`): ``Trajectory``, ``read_trajectory``, ``write_trajectory``,
  ``read_file_list``, ``write_file_list``, ``ImuData``, ``read_imu``, ``write_imu``,
  ``Intrinsics``, ``read_intrinsics``, ``write_intrinsics``, ``Sequence``, ``load_sequence``,
  ``associate``, ``read_blank``, ``TumFormatError``.
- labels (:mod:`.labels`, section 2.2): ``error_rate_labels``, ``labels_from_files``,
  ``ErrorRateLabels``, ``finite_difference``.
- odometry (:mod:`.odometry`): ``RGBDOdometry``, ``TrackInfo``, ``run_on_sequence``.
- stubs (:mod:`.stubs`): ``write_stubs``, ``stub_config``.
- baseline (imported from their modules): :mod:`.features` (``image_features``,
  ``lbp_histogram``, ``brisk_keypoints``, ``harris_corners``, ``blank_fraction_from_image``),
  :mod:`.regressors` (``REGRESSORS``, ``make_regressor``, ``compare_regressors``,
  ``score_predictions``, ``contiguous_splits``), :mod:`.pipeline` (``prepare_flight``,
  ``flight_features``, ``blank_view_ratio``), :mod:`.feature_memo` (the per-image feature
  memo notebook 02 shares), :mod:`.plots`, :mod:`.bench`.
"""

from perceptlab.fidelity.flights import Flight, imu_measurements, plan_waypoints, sample_flight
from perceptlab.fidelity.formats import (
    ImuData,
    Intrinsics,
    Sequence,
    Trajectory,
    TumFormatError,
    associate,
    load_sequence,
    read_blank,
    read_file_list,
    read_imu,
    read_intrinsics,
    read_trajectory,
    write_file_list,
    write_imu,
    write_intrinsics,
    write_trajectory,
)
from perceptlab.fidelity.labels import (
    ErrorRateLabels,
    error_rate_labels,
    finite_difference,
    labels_from_files,
)
from perceptlab.fidelity.odometry import RGBDOdometry, TrackInfo, run_on_sequence
from perceptlab.fidelity.stubs import stub_config, write_stubs
from perceptlab.fidelity.twin import (
    TwinConfig,
    ensure_twin,
    flight_dirs,
    full_config,
    generate_twin,
    simulate_flight,
    tango_room,
    write_flight,
)

__all__ = [
    "Flight",
    "imu_measurements",
    "plan_waypoints",
    "sample_flight",
    "ErrorRateLabels",
    "error_rate_labels",
    "finite_difference",
    "labels_from_files",
    "RGBDOdometry",
    "TrackInfo",
    "run_on_sequence",
    "stub_config",
    "write_stubs",
    "ImuData",
    "Intrinsics",
    "Sequence",
    "Trajectory",
    "TumFormatError",
    "associate",
    "load_sequence",
    "read_blank",
    "read_file_list",
    "read_imu",
    "read_intrinsics",
    "read_trajectory",
    "write_file_list",
    "write_imu",
    "write_intrinsics",
    "write_trajectory",
    "TwinConfig",
    "ensure_twin",
    "flight_dirs",
    "full_config",
    "generate_twin",
    "simulate_flight",
    "tango_room",
    "write_flight",
]
