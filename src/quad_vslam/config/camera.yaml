# camera_node parameters: written from quad_vslam/params.py (CAMERA_NODE) by
# scripts/write_params.py; edit the table, not this file.
/camera_node:
  ros__parameters:
    source: '0'  # device index or path, video file, or image folder
    calibration_file: ''  # camera_calibration YAML (the ROS camera driver format); empty = uncalibrated guess (fx = fy = width)
    frame_id: camera_optical  # frame_id of image and camera info
    rate: 30.0  # frame rate for folders and files; 0 = the file's own rate [Hz]
    width: 640  # requested device width [px]
    height: 480  # requested device height [px]
    fps: 30.0  # requested device frame rate [Hz]
    loop: true  # restart a file or folder at its end (else stop publishing)
    retry_period: 1.0  # time between attempts to reopen a lost device [s]
    rt_priority: 10  # SCHED_FIFO priority of the node's threads (1..99): a frame is processed ahead of every normal process; 0 = normal scheduling at nice. Needs CAP_SYS_NICE or an rtprio limit, else a warning and nice
    nice: -10  # nice value of the node's threads when rt_priority is 0 or refused: below 0 weighs the vision path above normal processes; needs CAP_SYS_NICE or a nice limit, else a warning and the normal priority
