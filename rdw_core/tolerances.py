"""The path model's numerical tolerances, shared by the numpy contact trace and its compiled
kernel so that both draw the same lines."""

# Below this |curvature| (1/m) a path is straight: its radius is over a million kilometres.
TINY_CURVATURE = 1e-12

# A hit this close to the pose (metres) is at the pose: a pose on the buffer's edge, heading
# in, meets it at arc length 0, though rounding may put the hit a hair behind it, and its
# angle a whole turn (or, on a straight path, an infinity) away.
AT_START = 1e-9
