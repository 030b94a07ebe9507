# Parameters of every mhstp node (`NODE --ros-args --params-file mhstp.yaml`, `mhstp bringup
# --params-file`, mhstp_pipeline). One `/**:` section: it applies whatever a node is called and
# whichever namespace it runs in (-r __node:=..., -r __ns:=/robot1). Each node reads only the
# parameters it declares; a name several nodes declare (model_path, diagnostics_period_s) is
# shared. `NODE --help` lists every parameter with its range and meaning.
/**:
  ros__parameters:
    # -- every stage node -------------------------------------------------------------------
    model_path: ""               # the .npz written by `mhstp train` (features, segmenter,
                                 # classifier; danger_alert checks danger_labels against it)
    diagnostics_period_s: 1.0    # /diagnostics period (s, steady clock)
    # no_input_warn_s is left to each node's default (5 s for the stream stages; 0 = off for
    # danger_alert, whose input, actions, is sparse by nature). Set it here to override all.

    # -- skeleton_adapter: driver skeletons -> canonical `skeletons` -------------------------
    driver: azure                # azure | kinect2 | kinect2_poses | nite | canonical | pose_array
    axes: ""                     # "" = from header.frame_id; else a preset (rep103, optical,
                                 # kinect, openni) or e.g. "+z-x-y"
    units: ""                    # "" = the frame table's (m); m | cm | mm
    frame_prefix: ""             # the Azure Kinect driver's tf_prefix
    joint_order: []              # kinect2 / kinect2_poses / pose_array only; [] = default order
    min_joints: 10               # fewest mapped canonical joints of a kept body
    max_bodies: 16               # most bodies kept per message
    max_items: 1024              # most markers / poses / transforms / joint points per message
    skeleton_qos: reliable       # reliable | best_effort (drivers with the sensor-data profile)
    nite_swap_left_right: true   # nite: openni_tracker names joints as in a mirror
    nite_child_prefix: ""
    nite_max_skew_s: 0.015

    # -- mhstp_features: canonical skeletons -> short MH-STP windows (min_joints, max_bodies
    #    and max_items above apply to it too) -------------------------------------------------
    body_timeout_s: 2.0          # forget a body not received for this long (receive clock);
                                 # its pending action is decided first (features); a body
                                 # lost while falling is a fall (danger_alert)

    # -- segmenter and action_classifier (both must see the same values) --------------------
    confirm_windows: 0           # neutral windows that end a run; 0 = the model's
    min_run_windows: 0           # shortest decided run (windows); 0 = the model's
    max_run_windows: 0           # a run this long is decided at once; 0 = the model's

    # -- action_classifier -------------------------------------------------------------------
    alert_short_runs: true       # decide too-short runs and publish those of danger_labels
    novelty: model               # model | on | off: reject runs unlike every training clip
    novelty_quantile: -1.0       # -1 = the model's; else in [0, 1) (docs/online.md)
    early_warning: false         # provisional actions while a run goes on (docs/online.md,
                                 # "Early warning"); danger_alert makes them suspected alerts
    early_scorer: both           # both (stage 1 and 2 agree) | stage1 (action graph,
                                 # forward) | stage2 (stage 2 on the frames so far)
    early_threshold: 0.5         # probability the leading danger class must reach
    early_min_windows: 4         # windows of the run before its first check
    early_every: 1               # windows between two checks of a run
    early_agree: 1               # consecutive checks that must agree on the class

    # -- danger_alert and action_classifier -------------------------------------------------
    # Both refuse to start without danger_labels ([] explicitly: no alerts). They must be
    # class names of the model (`mhstp train` prints them): a name the model cannot output is
    # refused at start-up, so a typo cannot disable an alert.
    danger_labels: [bend, sit_down, stand_up]   # KARD names: fall-risk actions
    alert_on_unknown: false      # also alert on actions seen but not recognised

    # -- danger_alert: alert records (docs/ros_nodes.md, "Alert records") ---------
    source_id: ""                # robot / camera id in every alert; "" = this host's name
    alert_policy: ""             # YAML of per-class severity / min_confidence / debounce_s /
                                 # cooldown_s (e.g. config/alert_policy.yaml); "" = all high
    escalation_period_s: 60.0    # re-send an unacknowledged alert this often (s); 0 = never
    journal_path: ""             # "" = $XDG_STATE_HOME/mhstp/alerts-<source_id>.jsonl
                                 # (~/.local/state/mhstp/... without XDG_STATE_HOME)
    journal_max_records: 10000   # compact the journal to its open alerts above this many lines
    journal_on_corrupt: refuse   # refuse | rotate (rename aside, start a new journal)
    fall_detection: true         # fall alerts from the kinematic rule on `skeletons`
                                 # (docs/falls.md); no trained class or danger_labels needed

    # -- scene_visualizer (optional, `mhstp bringup --visualize`): RViz markers --------------
    label_hold_s: 10.0           # how long a decision stays shown above its body (s)
    max_rate_hz: 15.0            # most marker arrays per second
