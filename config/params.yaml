# Parameters of the promp_predictor node (ros2 run promp_predictor node --ros-args
# --params-file params.yaml). Every value here is the default. All can be changed at run time
# with `ros2 param set /promp_predictor NAME VALUE`; out-of-range values are refused.
# Floating-point parameters need a decimal point (1.0, not 1).
# "/**/promp_predictor" is the node in any namespace (/left/promp_predictor too: two wrists);
# a plain "promp_predictor:" would reach /promp_predictor only.
/**/promp_predictor:
  ros__parameters:
    # Model file (.npz, from `promp-predictor train`). Empty: the demo model shipped with the
    # package. Changing it at run time loads the new model and swaps it in at the next pose; a
    # file that fails to load is refused and the old model keeps running.
    model_path: ""
    # Classification method: default (joint class-and-speed posterior, ours), paper (the
    # paper's: DTW rescaling and a rolling ProMP window) or euclidean (the last position goes to
    # the nearest learned end point; a baseline).
    method: "default"
    # The one to tune: the minimum class probability for ~/label to name a class; below it the
    # label is "None". Higher: later but fewer wrong decisions. In [0, 1]; takes effect at the
    # next prediction.
    threshold: 0.8
    # Publish ~/markers (visualization_msgs/MarkerArray) for RViz and Foxglove: per class a
    # sphere at its mean end point (alpha: the class's probability) with its name and
    # probability, and the predicted path; the published label's are larger; and, with each
    # forecast, the 95% ellipsoids of the forecast goal and along its path. false: none.
    markers: true
    # At most one forecast (~/forecast/goal, path, uncertainty, arrival and the markers'
    # ellipsoids) per forecast_period seconds (wall time), computed after the prediction's
    # outputs are out and only while one of those topics has a subscriber. 0: one per
    # prediction. In [0, 1].
    forecast_period: 0.05
    # --- segmentation: a change restarts the segmenter (the movement under way is dropped) ---
    # A movement ends (and the next one starts at the rest position) once the wrist has stayed
    # within reset_distance (m) for reset_time (s, >= 0.05).
    reset_time: 0.3
    reset_distance: 0.05
    # Poses within this distance (m) of the rest position (tremor averaged) still count as "not
    # yet started": a movement begins at the last of them.
    onset_distance: 0.005
    # Samples (at the model's rate) a movement needs before the first prediction (>= 1).
    min_points: 3
    # A gap (s, >= 0.05) between poses longer than this starts a new movement; shorter gaps
    # (dropped frames) are interpolated.
    max_gap: 0.5
    # Speed (m/s) between consecutive poses above which a pose is rejected as a jump (marker
    # swap or glitch).
    max_speed: 10.0
    # Header frame_id the poses must carry. Empty: the first frame seen, then only that one.
    frame_id: ""
    # A movement longer than this many samples (30 s at 100 Hz) is reset.
    max_points: 3000
    # --- adaptation to the person (docs/adaptation.md) ---
    # After each movement that ends with a label, adapt the model to the person (built off the
    # executor thread, swapped in for the next movement). The service ~/adapt_reset
    # (std_srvs/Trigger) goes back to the base model (a new person).
    adapt: false
    # Without targets_path, a movement is labelled by the model's own prediction at its end
    # when that is at least this probable (in [0.5, 1]).
    adapt_min_probability: 0.95
    # Targets file (YAML, as `promp-predictor extract --targets` takes): a movement is labelled
    # by the nearest target within the labelling radius. Empty: labels from the model itself.
    targets_path: ""
    # --- the commitment a robot acts on (~/commitment, docs/ros.md) ---
    # A change applies from the next movement on.
    # When the node commits to a class on ~/commitment (latched): expected_gain (ours: commit
    # when p * min(arrival, commitment_travel) >= (1 - p) * commitment_price, p the likeliest
    # class's probability, arrival the forecast's time until the hand stops), threshold (the
    # first class at commitment_threshold), label (the first ~/label, the paper's) or none
    # (never). While it is not none, the node forecasts every forecast_period even when nobody
    # subscribes to ~/forecast/*.
    commitment_rule: "expected_gain"
    # With commitment_rule threshold: the probability a class needs (in [0, 1]).
    commitment_threshold: 0.8
    # expected_gain: the seconds a wrong commitment costs (in [0, 100]; higher: later, surer).
    commitment_price: 4.0
    # expected_gain: the robot's travel time to a target (s, in [0, 10]): the most it gains.
    commitment_travel: 0.37
    # Seconds the rule's criterion must hold for the same class before it commits (in [0, 10]).
    commitment_hold: 0.0
    # expected_gain: a standing commitment is retracted when its class's probability falls
    # below this (in [0, 1]).
    commitment_retract_below: 0.3
