# The two commands of the README:
#   make demo   set up, then run the default scenario (results in results/)
#   make test   set up, then run the whole test suite
# and `make results`, which regenerates every number README.md quotes.
# Set-up installs Debian packages when run as root (open3d needs libusb-1.0-0,
# headless rendering needs libegl1, tests/test_recording.py opens the Meshcat
# recording in headless chromium), then every Python dependency into .venv.

VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.setup-stamp
SYSTEM_PACKAGES := libusb-1.0-0 libegl1 libgl1-mesa-dri graphviz chromium \
	chromium-driver
RESULTS := results

.PHONY: setup demo test results system-packages clean

setup: $(STAMP)

system-packages:
	@missing=""; for p in $(SYSTEM_PACKAGES); do \
	  dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else \
	    echo "Please install these Debian packages first (as root):$$missing"; exit 1; \
	  fi; \
	fi

$(STAMP): pyproject.toml | system-packages
	test -x $(PY) || python3.11 -m venv $(VENV) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test]"
	touch $(STAMP)

demo: setup
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim run --out $(RESULTS)/default

# The suite in parallel on up to 4 processes (a closed-loop trial takes a
# core; each process needs about 2 GB).
test: setup
	DRAKE_ALLOW_NETWORK=meshcat $(PY) -m pytest -q -ra -n auto --maxprocesses 4 --dist worksteal

# Every number and figure README.md quotes, from the JSON these write (about
# thirty hours on 2 cores: the five 50-trial can sweeps, one with the arm
# calibrated and one with its fits' normals too, and the 25-trial sweeps
# over the objects, plain, with the
# probe, with one model error in the fit, with each sample's own, with the
# model's normal error and with both, about one to two hours each).
# README's tables say which of these made them.
RUN := DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim run
# The oracle world's 12 N push at the can's top (README, "Tracking").
IDEAL_PUSH := disturbance: {enabled: true, start_after: 0.5, duration: 0.15, force_W: [0, 12, 0], p_BoBq_B: [0, 0, 0.11]}
# Push's push at 15 N instead of 10 (README, "Placing from the latest estimate").
SHOVE := disturbance: {force_W: [0.0, 15.0, 0.0]}
FILTER_DRIVES := tracking: {drives_controller: true}
LATEST := controller: {place_from_latest: true}
# The camera frames' error correlation time, as results/consistency_regrip.json
# measured it for the tracker's frames (README, "The arm calibrated against
# the camera").
CORRELATED := tracking: {vision_correlation_s: 1.9}
# The belief started on three agreeing recognitions, and slip judged only on
# contacts held through a full window (README, "Starting on agreeing
# recognitions").
INITIATION := initiation_recognitions: 3
FULL_WINDOW := slip: {full_window: true}
# The recognitions' depth blind to the can's turn about its axis, and their
# ICP keeping the features' turn (README, "The turn the depth cannot see";
# the tracks from recognitions keep it with tracker: {keep_recognition_turn: true}).
TURN_FEATURES := vision: {recognition: {revolution_turn_from_features: true}}
TURN_FEATURES_ICP := vision: {recognition: {revolution_turn_from_features: true, icp_keeps_feature_turn: true}}
TURN_TRACKING := revolution_turn_from_recognitions: true, tracker: {keep_recognition_turn: true}
# The filter's pose in W through the palm pose at the encoders' latest
# reading, and the arm's joints read as an arm's encoders read them
# (ARM_JOINT_ANGLE_NOISE_STD in fusion_systems/contact_sensing/configs.py;
# README, "The palm pose the estimate rides on").
LATEST_PALM := latest_palm_pose: true
ARM_ENCODERS := joint_encoders: {arm_position_noise_std: 0.0001, arm_position_resolution: 0.0}
# SIFT on brightness-equalised images, and the model's keypoints on the
# enlarged crop as recognition's (README, Benchmarks, Vision: "SIFT settings").
EQUALISED := {equalise_brightness: true}
SIFT_SETTINGS := vision: {recognition: $(EQUALISED), model: {acquisition: {equalise_brightness: true, upsample_below: 200}}}
TURN_FEATURES_ICP_SIFT := vision: {recognition: {revolution_turn_from_features: true, icp_keeps_feature_turn: true, equalise_brightness: true}, model: {acquisition: {equalise_brightness: true, upsample_below: 200}}}
TURN_FEATURES_ICP_UPSAMPLED := vision: {recognition: {revolution_turn_from_features: true, icp_keeps_feature_turn: true}, model: {acquisition: {upsample_below: 200}}}
TURN_FEATURES_ICP_EQUALISED := vision: {recognition: {revolution_turn_from_features: true, icp_keeps_feature_turn: true, equalise_brightness: true}, model: {acquisition: $(EQUALISED)}}

results: setup
	$(RUN) --out $(RESULTS)/default
	$(RUN) --scenario_text '{vision: {recognition: $(EQUALISED), model: {acquisition: $(EQUALISED)}}}' --out $(RESULTS)/default_equalised
	$(RUN) --scenario_text '{vision: {model: {acquisition: {upsample_below: 200}}}}' --out $(RESULTS)/default_upsampled
	$(RUN) --scenario_text '{$(SIFT_SETTINGS)}' --out $(RESULTS)/default_sift_settings
	for setting in UPSAMPLED EQUALISED; do \
	  case $$setting in UPSAMPLED) text='$(TURN_FEATURES_ICP_UPSAMPLED)'; out=upsampled;; *) text='$(TURN_FEATURES_ICP_EQUALISED)'; out=equalised;; esac; \
	  $(RUN) --scenario_name Push --scenario_text "{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING)}, $$text}" --out $(RESULTS)/push_arm_calibrated_initiation_full_window_revolution_features_icp_tracks_$$out; done
	$(RUN) --scenario_name Ideal --out $(RESULTS)/ideal
	$(RUN) --scenario_name ArmCalibrated --out $(RESULTS)/arm_calibrated
	$(RUN) --scenario_name Push --scenario_text '{arm_calibration: {enabled: true}}' --out $(RESULTS)/push_arm_calibrated
	$(RUN) --scenario_name Slip --scenario_text '{arm_calibration: {enabled: true}}' --out $(RESULTS)/slip_arm_calibrated
	for run in "Push push" "Slip slip"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text '{$(CORRELATED)}' --out $(RESULTS)/$$2_vision_correlation; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, $(CORRELATED)}' --out $(RESULTS)/$$2_arm_calibrated_vision_correlation; done
	$(RUN) --scenario_name Push --out $(RESULTS)/push
	$(RUN) --scenario_name Slip --out $(RESULTS)/slip
	$(RUN) --scenario_name Regrip --out $(RESULTS)/regrip
	$(RUN) --scenario_name Push --scenario_text '{tracking: {contact_prior: false}}' --out $(RESULTS)/push_contact_only_fits
	$(RUN) --scenario_name Slip --scenario_text '{tracking: {contact_prior: false}}' --out $(RESULTS)/slip_contact_only_fits
	$(RUN) --scenario_name Regrip --scenario_text '{tracking: {contact_prior: false}}' --out $(RESULTS)/regrip_contact_only_fits
	$(RUN) --scenario_name Ideal --scenario_text '{tracking: {enabled: true}, $(IDEAL_PUSH)}' --out $(RESULTS)/ideal_push
	$(RUN) --scenario_name Ideal --scenario_text '{tracking: {enabled: true, contact_prior: false}, $(IDEAL_PUSH)}' --out $(RESULTS)/ideal_push_contact_only_fits
	for scenario in Push Slip Regrip; do \
	  name=$$(echo $$scenario | tr A-Z a-z); \
	  $(RUN) --scenario_name $$scenario --scenario_text '{tracking: {drives_controller: true}}' --out $(RESULTS)/$${name}_filter_drives; done
	for run in "Push 1" "Push 2" "Slip 1"; do set -- $$run; \
	  name=$$(echo $$1 | tr A-Z a-z)_seed$$2; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2}" --out $(RESULTS)/$$name; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, tracking: {contact_prior: false}}" --out $(RESULTS)/$${name}_contact_only_fits; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, tracking: {drives_controller: true}}" --out $(RESULTS)/$${name}_filter_drives; done
	for run in "Push 0 push" "Slip 0 slip" "Regrip 0 regrip" "Push 1 push_seed1" "Push 2 push_seed2" "Slip 1 slip_seed1"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, tracking: {re_anchor_recognitions: 3}}" --out $(RESULTS)/$$3_re_anchor; done
	for run in "Push 0 push" "Slip 0 slip" "Regrip 0 regrip" "Push 1 push_seed1" "Slip 1 slip_seed1"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, tracking: {tracks_measure_rotation: false}}" --out $(RESULTS)/$$3_translation_tracks; done
	for run in "Push push" "Slip slip" "Regrip regrip"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text '{tracking: {$(INITIATION)}}' --out $(RESULTS)/$$2_initiation; \
	  $(RUN) --scenario_name $$1 --scenario_text '{tracking: {$(FULL_WINDOW)}}' --out $(RESULTS)/$$2_full_window; done
	for run in "Push 0 push" "Slip 0 slip" "Regrip 0 regrip" "Push 1 push_seed1" "Push 2 push_seed2" "Slip 1 slip_seed1"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, tracking: {$(INITIATION), $(FULL_WINDOW)}}" --out $(RESULTS)/$$3_initiation_full_window; done
	for run in "Push push" "Slip slip"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION)}}' --out $(RESULTS)/$$2_arm_calibrated_initiation; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(FULL_WINDOW)}}' --out $(RESULTS)/$$2_arm_calibrated_full_window; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW)}}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), tracks_measure_rotation: false}}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window_translation_tracks; done
	for run in "Push push" "Slip slip" "Regrip regrip"; do set -- $$run; \
	  [ $$1 != Regrip ] || $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW)}}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), revolution_turn_from_recognitions: true}}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window_revolution; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), revolution_turn_from_recognitions: true}, $(TURN_FEATURES)}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window_revolution_features; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), revolution_turn_from_recognitions: true}, $(TURN_FEATURES_ICP)}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window_revolution_features_icp; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING)}, $(TURN_FEATURES_ICP)}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window_revolution_features_icp_tracks; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING)}, $(TURN_FEATURES_ICP_SIFT)}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window_revolution_features_icp_tracks_sift_settings; done
	for run in "Push 1 push_seed1" "Push 2 push_seed2" "Slip 1 slip_seed1"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW)}}" --out $(RESULTS)/$$3_arm_calibrated_initiation_full_window; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING)}, $(TURN_FEATURES_ICP)}" --out $(RESULTS)/$$3_arm_calibrated_initiation_full_window_revolution_features_icp_tracks; done
	for run in "Push push" "Slip slip" "Regrip regrip"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text '{tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING)}, $(TURN_FEATURES_ICP)}' --out $(RESULTS)/$$2_initiation_full_window_revolution_features_icp_tracks; \
	  $(RUN) --scenario_name $$1 --scenario_text '{tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING), $(LATEST_PALM)}, $(TURN_FEATURES_ICP)}' --out $(RESULTS)/$$2_initiation_full_window_revolution_features_icp_tracks_latest_palm; done
	for run in "Push push" "Slip slip" "Regrip regrip"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING), $(LATEST_PALM)}, $(TURN_FEATURES_ICP)}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window_revolution_features_icp_tracks_latest_palm; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, $(ARM_ENCODERS), tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING)}, $(TURN_FEATURES_ICP)}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window_revolution_features_icp_tracks_arm_encoders; \
	  $(RUN) --scenario_name $$1 --scenario_text '{arm_calibration: {enabled: true}, $(ARM_ENCODERS), tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING), $(LATEST_PALM)}, $(TURN_FEATURES_ICP)}' --out $(RESULTS)/$$2_arm_calibrated_initiation_full_window_revolution_features_icp_tracks_latest_palm_arm_encoders; done
	for run in "Push 1 push_seed1" "Slip 1 slip_seed1"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, arm_calibration: {enabled: true}, $(ARM_ENCODERS), tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING), $(LATEST_PALM)}, $(TURN_FEATURES_ICP)}" --out $(RESULTS)/$$3_arm_calibrated_initiation_full_window_revolution_features_icp_tracks_latest_palm_arm_encoders; done
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/held_error.py --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING)}, $(TURN_FEATURES_ICP)}' --json $(RESULTS)/held_error_push_every_turn_switch.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/held_error.py --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING), $(LATEST_PALM)}, $(TURN_FEATURES_ICP)}' --json $(RESULTS)/held_error_push_every_turn_switch_latest_palm.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/held_error.py --scenario_text '{arm_calibration: {enabled: true}, $(ARM_ENCODERS), tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING)}, $(TURN_FEATURES_ICP)}' --json $(RESULTS)/held_error_push_every_turn_switch_arm_encoders.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/held_error.py --scenario_text '{arm_calibration: {enabled: true}, $(ARM_ENCODERS), tracking: {$(INITIATION), $(FULL_WINDOW), $(TURN_TRACKING), $(LATEST_PALM)}, $(TURN_FEATURES_ICP)}' --json $(RESULTS)/held_error_push_every_turn_switch_latest_palm_arm_encoders.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/filter_trace.py --scenario_text '{arm_calibration: {enabled: true}}' --until 8.5 --json $(RESULTS)/filter_trace_push_arm_calibrated.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/filter_trace.py --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION)}}' --until 8.5 --json $(RESULTS)/filter_trace_push_arm_calibrated_initiation.json
	for scenario in Push Slip; do \
	  DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/filter_trace.py --scenario_name $$scenario --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW)}}' --json $(RESULTS)/filter_trace_$$(echo $$scenario | tr A-Z a-z)_arm_calibrated_initiation_full_window.json; \
	  DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/filter_trace.py --scenario_name $$scenario --scenario_text '{arm_calibration: {enabled: true}, tracking: {$(INITIATION), $(FULL_WINDOW), revolution_turn_from_recognitions: true}}' --json $(RESULTS)/filter_trace_$$(echo $$scenario | tr A-Z a-z)_arm_calibrated_initiation_full_window_revolution.json; done
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/filter_trace.py --scenario_text '{random_seed: 1}' --until 12.5 --json $(RESULTS)/filter_trace_push1.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/filter_trace.py --scenario_text '{random_seed: 1, tracking: {re_anchor_recognitions: 3}}' --until 12.5 --json $(RESULTS)/filter_trace_push1_re_anchor.json
	for run in "Push 0 push" "Slip 0 slip" "Regrip 0 regrip" "Push 1 push_seed1" "Push 2 push_seed2" "Slip 1 slip_seed1"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, tracking: {revolution_turn_from_recognitions: true}}" --out $(RESULTS)/$$3_revolution; done
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/filter_trace.py --scenario_text '{random_seed: 1, tracking: {revolution_turn_from_recognitions: true}}' --until 12.5 --json $(RESULTS)/filter_trace_push1_revolution.json
	for run in "Push 0 push" "Slip 0 slip" "Regrip 0 regrip" "Push 1 push_seed1" "Push 2 push_seed2" "Slip 1 slip_seed1"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, tracking: {palm_error_state: true}}" --out $(RESULTS)/$$3_palm_state; \
	  DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/consistency.py --scenario_name $$1 --scenario_text "{random_seed: $$2, tracking: {palm_error_state: true}}" --json $(RESULTS)/consistency_$$3_palm_state.json; done
	for run in "Default 0 default" "Push 0 push" "Slip 0 slip" "Regrip 0 regrip" "Push 1 push_seed1" "Push 2 push_seed2" "Slip 1 slip_seed1"; do set -- $$run; \
	  DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/consistency.py --scenario_name $$1 --scenario_text "{random_seed: $$2}" --json $(RESULTS)/consistency_$$3.json; done
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/consistency.py --scenario_text '{random_seed: 1, tracking: {revolution_turn_from_recognitions: true}}' --json $(RESULTS)/consistency_push_seed1_revolution.json
	for run in "Default 0 default" "Push 1 push_seed1"; do set -- $$run; \
	  DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/consistency.py --scenario_name $$1 --scenario_text "{random_seed: $$2, vision: {recognition: {revolution_turn_from_features: true}}}" --json $(RESULTS)/consistency_$$3_revolution_features.json; done
	for run in "Push 0 push" "Slip 0 slip" "Regrip 0 regrip" "Push 1 push_seed1" "Push 2 push_seed2" "Slip 1 slip_seed1"; do set -- $$run; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, $(LATEST)}" --out $(RESULTS)/$$3_place_from_latest; \
	  $(RUN) --scenario_name $$1 --scenario_text "{random_seed: $$2, $(LATEST), $(FILTER_DRIVES)}" --out $(RESULTS)/$$3_filter_drives_place_from_latest; done
	for seed in 0 1 2; do \
	  $(RUN) --scenario_name Push --scenario_text "{random_seed: $$seed, $(SHOVE)}" --out $(RESULTS)/shove_seed$$seed; \
	  $(RUN) --scenario_name Push --scenario_text "{random_seed: $$seed, $(SHOVE), $(LATEST)}" --out $(RESULTS)/shove_seed$${seed}_place_from_latest; \
	  $(RUN) --scenario_name Push --scenario_text "{random_seed: $$seed, $(SHOVE), $(FILTER_DRIVES)}" --out $(RESULTS)/shove_seed$${seed}_filter_drives; \
	  $(RUN) --scenario_name Push --scenario_text "{random_seed: $$seed, $(SHOVE), $(FILTER_DRIVES), $(LATEST)}" --out $(RESULTS)/shove_seed$${seed}_filter_drives_place_from_latest; done
	$(RUN) --scenario_text '{random_seed: 1}' --out $(RESULTS)/default_seed1
	$(RUN) --scenario_name DefaultTwoCameras --out $(RESULTS)/two_cameras_0
	$(RUN) --scenario_name DefaultTwoCameras --scenario_text '{random_seed: 1}' --out $(RESULTS)/two_cameras_1
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/reality_gap.py --trials 1 --objects can --json $(RESULTS)/reality_gap.json --plot $(RESULTS)/reality_gap.png
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 50 --out $(RESULTS)/sweep
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 8 --out $(RESULTS)/sweep8
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 8 --scenario_text '{$(SIFT_SETTINGS)}' --out $(RESULTS)/sweep8_sift_settings
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --trials 25 --out $(RESULTS)/sweep_objects
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --trials 25 --scenario_text '{controller: {probe_finger: middle}, simulation_duration: 25.0}' --out $(RESULTS)/sweep_objects_probe
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --trials 25 --scenario_text '{rectifier: {options: {model_sigma: 0.0008}}}' --out $(RESULTS)/sweep_objects_model_sigma
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --trials 25 --scenario_text '{rectifier: {model_errors: true}}' --out $(RESULTS)/sweep_objects_model_errors
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --trials 25 --scenario_text '{rectifier: {model_normal_errors: true}}' --out $(RESULTS)/sweep_objects_model_normal_errors
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --trials 25 --scenario_text '{rectifier: {model_errors: true, model_normal_errors: true}}' --out $(RESULTS)/sweep_objects_both_model_errors
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 50 --scenario_text '{rectifier: {model_errors: true, model_normal_errors: true}}' --out $(RESULTS)/sweep_both_model_errors
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 50 --scenario_text '{rectifier: {options: {revolution_turn_from_prior: true}}}' --out $(RESULTS)/sweep_revolution
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 25 --scenario_text '{$(LATEST)}' --out $(RESULTS)/sweep_place_from_latest
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 50 --scenario_text '{arm_calibration: {enabled: true}}' --out $(RESULTS)/sweep_arm_calibrated
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 10 --scenario_text '{arm_calibration: {enabled: true}, vision: {recognition: {method: combined}}}' --out $(RESULTS)/sweep_combined_first10
	for s in 5 28 32; do DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 1 --first_seed $$s --scenario_text '{arm_calibration: {enabled: true}, vision: {recognition: {method: combined}}}' --out $(RESULTS)/sweep_combined_seed_$$s; done
	for s in 13 36 45 49; do DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 1 --first_seed $$s --scenario_text '{arm_calibration: {enabled: true}, simulation_duration: 30.0}' --out $(RESULTS)/sweep_30s_seed_$$s; done
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 10 --scenario_text '{arm_calibration: {enabled: true}, vision: {model: {views: 4}}}' --out $(RESULTS)/sweep_multi_view_first10
	for s in 28 32; do DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 1 --first_seed $$s --scenario_text '{arm_calibration: {enabled: true}, vision: {model: {views: 4}}}' --out $(RESULTS)/sweep_multi_view_seed_$$s; done
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 50 --scenario_text '{arm_calibration: {enabled: true}, rectifier: {normal_neighbours: 80}}' --out $(RESULTS)/sweep_normal_neighbours
	DRAKE_ALLOW_NETWORK=meshcat $(VENV)/bin/fusion-sim sweep --objects can --trials 25 --first_seed 25 --scenario_text '{arm_calibration: {enabled: true}, rectifier: {normal_neighbours: 80, options: {contact_side_check: true}}}' --out $(RESULTS)/sweep_contact_side_check_seeds25
	$(RUN) --scenario_text '{rectifier: {normal_neighbours: 80}}' --out $(RESULTS)/default_normal_neighbours
	$(RUN) --scenario_name Probe --out $(RESULTS)/probe
	$(RUN) --scenario_name Ideal --scenario_text '{controller: {probe_finger: middle}, simulation_duration: 25.0}' --out $(RESULTS)/ideal_probe
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/rectifier.py --objects can --trials 200 --fusion-trials 25 --cases paper_sim,scanned_5_contacts,scanned_3_contacts,large_error --solvers paper,fast,fast_prior,scipy_lm --json $(RESULTS)/rectifier.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/contact_localisation.py --json $(RESULTS)/contact_localisation.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/vision.py --trials 16 --json $(RESULTS)/vision.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/vision.py --trials 16 --recognition '$(EQUALISED)' --acquisition '$(EQUALISED)' --json $(RESULTS)/vision_equalised.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/vision.py --trials 16 --acquisition '{upsample_below: 200}' --json $(RESULTS)/vision_upsampled.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/vision.py --trials 16 --recognition '$(EQUALISED)' --acquisition '{equalise_brightness: true, upsample_below: 200}' --json $(RESULTS)/vision_equalised_upsampled.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/vision.py --trials 16 --recognition '$(EQUALISED)' --acquisition '{equalise_brightness: true, upsample_below: 200}' --target-only --json $(RESULTS)/vision_target_only.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/vision.py --trials 16 --recognition '{equalise_brightness: true, fpfh: {texture_check: true}}' --acquisition '{equalise_brightness: true, upsample_below: 200}' --target-only --json $(RESULTS)/vision_texture_check.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/vision.py --trials 16 --recognition '{equalise_brightness: true, fpfh: {texture_check: true}}' --acquisition '{equalise_brightness: true, upsample_below: 200}' --target-only --self-filter --json $(RESULTS)/vision_self_filter.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/self_filter.py --scenario_name Push --json $(RESULTS)/self_filter.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/tracking_profile.py --scenario_name Push --json $(RESULTS)/tracking_profile.json --out $(RESULTS)/profile_push
	$(PY) benchmarks/touched_surface.py --json $(RESULTS)/touched_surface.json
	$(PY) benchmarks/acquisition_error.py --json $(RESULTS)/acquisition_error.json
	for k in 60 80 120; do $(PY) benchmarks/acquisition_error.py --normal-neighbours $$k --json $(RESULTS)/acquisition_error_normal_neighbours_$$k.json; done
	$(PY) benchmarks/acquired_model_fit.py --trials 50 --json $(RESULTS)/acquired_model_fit.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/fit_trace.py --object 005_tomato_soup_can --seed 2 --json $(RESULTS)/fit_trace.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/fit_trace.py --object 005_tomato_soup_can --seed 2 --scenario_text '{rectifier: {model_errors: true}}' --json $(RESULTS)/fit_trace_model_errors.json
	DRAKE_ALLOW_NETWORK=meshcat $(PY) benchmarks/fit_trace.py --object 003_cracker_box --seed 1 --scenario_text '{vision: {model: {views: 4}}}' --json $(RESULTS)/fit_trace_cracker_views4.json
	$(PY) benchmarks/results_tables.py $(RESULTS)

clean:
	rm -rf $(VENV) $(RESULTS)
