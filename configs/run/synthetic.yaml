# Default synthetic drive; vo_core.synthetic.SyntheticConfig mirrors these values (a test checks).
# Lengths in metres, angles in degrees. The camera drives in the right lane of a two-lane road.
seed: 0                       # same config + seed -> same pixels
num_frames: 100
width: 416                    # render size; K comes from fov_deg (square pixels, centred)
height: 128
fov_deg: 82.0                 # horizontal field of view (KITTI colour cameras: ~82)
fps: 10.0                     # timestamps only
speed: 1.0                    # metres of road centre line per frame
curvature: 0.01               # bound on |d2x/dz2| of the centre line (1/m), ~ peak curvature
camera_height: 1.6
pitch_amplitude_deg: 0.5      # small body oscillations
roll_amplitude_deg: 0.3
lane_width: 3.5
shoulder_width: 2.5           # parked cars stand here
sidewalk_width: 3.0
buildings_per_100m: 7.0       # per side of the road
poles_per_100m: 5.0
parked_cars_per_100m: 2.5
hedges_per_100m: 6.0          # low hedges at the back of the sidewalk
num_moving_objects: 2         # even: lead car in our lane (faster); odd: oncoming in the left lane
lead_speed_ratio: 1.5         # x speed
oncoming_speed_ratio: 0.8     # x speed, opposite direction
far: 1000.0                   # depth of sky pixels; ground beyond it is sky
sun_azimuth_deg: 35.0
sun_elevation_deg: 50.0
texture_filter_px: 2.0        # texture box filter (pixel footprints): faithful warps vs sharpness
occlusion_tolerance: 0.01     # occluded when the neighbour sees a surface >1 % nearer
