"""The built-in detector: antipodal grasp sampling on a point cloud, checked by depth maps.

How it works, in the world frame (metres); the module doing each step in brackets:

1. Crop the cloud to the workspace, split off the table (points in a layer above the
   workspace's lower z as thick as the table points' noise, `table_layer`; the table is then a
   plane the hand stays above), thin it to voxels and drop floaters (`cloud`).
2. Estimate normals by PCA (unless given), lazily, only where asked (`cloud`).
3. Approach directions come from a fixed set: straight down and rings tilted from it (the
   top-down cone). For every direction, render the object points into an orthographic
   *front-depth map*: per pixel, the smallest coordinate along the approach, i.e. the first
   material the hand meets when it moves in along that direction (`front_depth`).
4. Sample contact points on the cloud. Each gets approaches (straight down, the set's direction
   closest to its inward normal, one random direction of the cone), closing directions (its
   normal projected across the approach, the antipodal choice, plus evenly turned ones), and
   several depths of the TCP behind the contact (`candidates`).
5. For every candidate, read the front-depth map along the closing axis under the pads (every
   cell across their breadth; `profile`). The run of occupied cells through the contact is the
   object between the fingers: it sets the opening width and re-centres the TCP. The candidate
   is dropped when the run is wider than the hand or the fingertips reach less than `min_depth`
   past its first material, when the columns the fingers sweep through on the way in hold
   material in front of the fingertips, when any corner of the hand goes below the table, when
   the hand casing's footprint holds material in front of its face (`evaluate`), or when the
   surface normals where the pads meet the run's ends fall outside the friction cone
   (`contacts`).
6. Score antipodality, support (how much of the pads' length the material between them fills),
   and approach (straight down is best), suppress near-duplicates, keep the best `top_k`, and
   tighten their widths to the points between the pads, the maps' cells overstate them
   (`grasps`). On a cloud that estimates the surfaces, drop the grasps that close on less
   material than `min_chord_estimated` (14 mm): a wall's pinch needs millimetres that only the
   true surfaces have (`SceneEstimate.true_surfaces`). Where none is left, steps 4 to 6 run
   once more on `retry_contacts` (1024) contacts sampled afresh: few candidates pass every
   check on some clouds, and 256 contacts can miss them all. `detector` runs these steps in
   order.

Because a front-depth map stores the first material along the approach, the finger and casing
checks cover the whole straight-line path in, not only the final pose. Isolated holes in a
noisy cloud are bridged by a gap tolerance along the closing axis; a hole that hides the
material a finger would land on cannot be told from free space.
"""

from rgbgrasp_agent.grasping.antipodal.candidates import approach_directions, candidate_depths
from rgbgrasp_agent.grasping.antipodal.cloud import table_layer
from rgbgrasp_agent.grasping.antipodal.config import AntipodalDetectorConfig
from rgbgrasp_agent.grasping.antipodal.detector import AntipodalGraspDetector

__all__ = [
    "AntipodalDetectorConfig",
    "AntipodalGraspDetector",
    "approach_directions",
    "candidate_depths",
    "table_layer",
]
