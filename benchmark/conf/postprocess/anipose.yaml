# Anipose-style triangulation of the ensemble median: undistort, DLT per camera pair, median over pairs,
# reproject through each camera. Needs calibration (its `rig` argument).
_target_: methods.postprocess.anipose_triangulation
_partial_: true
