"""RGB-D object detection with 3D boxes (C++: OpenCV dnn SSD, PCL) and face recognition.

Modules: `pipeline` (detections + depth -> 3D objects, no transport), `objects` (the object component),
`faces` (the face component), `facerec` (dlib's face encoder and the enrolment gallery), `settings`
(the configs), `odometry`; the C++ core is `_vision`.
"""
