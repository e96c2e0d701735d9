"""RGB-D object detection with 3D boxes (C++: OpenCV dnn SSD, PCL) and face recognition.

Modules: `pipeline` (detections + depth -> 3D objects, no transport), `objects` (the object component),
`faces` (the face component), `facerec` (dlib's face encoder and the enrolment gallery), `settings`
(the configs), `synthetic` (synthetic depth scenes for tests and benchmarks), `baseline` (the numpy box
steps the benchmark times the core against); the C++ core is `_vision`. The odometry both components use
is `mmr.odometry`.
"""
