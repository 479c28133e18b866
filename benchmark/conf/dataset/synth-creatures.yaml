# Procedural creatures: the generic pretraining corpus of `bench pretrain` (pretrain.datasets=[synth-creatures]),
# the renderer's ImageNet. Every session draws a new creature (2-6 legs, appendages in the other limb slots,
# random body, head, tail, colours and textures); every dataset seed a new rig of six cameras at random
# azimuths, elevations and distances. Never one of the benchmark's animals (benchmark/synthetic/animals/creature.py).
name: synth-creatures
version: 1
kind: synthetic
root: ${data_root}/${data_variant}synth-creatures
views: [view1, view2, view3, view4, view5, view6]
keypoints: null            # the preset's 18: head, snout, neck, body_front, body_back, tail_mid, tail_tip, limb<i>_mid/tip
calibrated: true
latent_dim: 3
fps: 100
image_size: [64, 64]       # (H, W) rendered size (CPU profile)
split: {val_fraction: 0.05, test_fraction: 0.25, n_train: [100, 200, 400, all]}
synthetic:
  preset: creature
  preset_version: 1
  seed: 0                  # the generation seed (bench data make and every run read it; `seed=` is a run's split and model seed)
  n_cameras: 6
  n_labeled_sessions: 8
  n_test_sessions: 2
  n_labeled: 400
  n_test: 100
  session_frames: 1000
  n_videos: 1
  video_frames: 300
  supersample: 2
  distortion: {k1: -0.1, k2: 0.02, p1: 0.0, p2: 0.0, k3: 0.0, jitter: 0.8}
  noise_std: 0.025
  lighting: {ambient: 0.4, diffuse: 0.7, gain_drift: 0.1, session_gain: 0.15}
  background: {brightness: 0.4, contrast: 0.35}
