# Example camera calibration in ROS camera_info YAML (what `rosrun camera_calibration cameracalibrator.py`
# and `camera_calibration_parsers` write): a 752x480 global-shutter camera with a wide lens.
# Replace it with your own camera's calibration (ROS or OpenCV cv2.FileStorage YAML, pinhole
# plumb_bob / rational_polynomial or fisheye equidistant); the vehicle configs next to it name it by a
# path relative to themselves. A bare calibration carries no mount: the vehicle config gives
# camera.R_q_c_rows / camera.p_q_c_m (T_C^Q, thesis (4.12)).
image_width: 752
image_height: 480
camera_name: ueye752
camera_matrix:
  rows: 3
  cols: 3
  data: [430.0, 0.0, 375.5, 0.0, 430.0, 239.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.25, 0.07, 0.0005, -0.0003, -0.008]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [430.0, 0.0, 375.5, 0.0, 0.0, 430.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
