# camera_node parameters.
/camera_node:
  ros__parameters:
    source: '0'                 # device index/path, video file, or image folder
    calibration_file: ''        # camera_calibration YAML (ROS camera driver format)
    frame_id: camera_optical
    rate: 30.0                  # folders / files [Hz]; 0 = the file's own rate
    width: 640                  # requested device size [px]
    height: 480
    fps: 30.0                   # requested device rate [Hz]
    loop: true
    retry_period: 1.0           # [s]
