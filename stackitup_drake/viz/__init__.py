"""Pictures: the front view beside the sketch and a 3D view of a structure (views), the sketch's detections
(detections), and the robot building it (snapshots). Images are BGR arrays; images.write_png writes them."""
