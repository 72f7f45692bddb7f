"""The grasp data engine: propose grasps on any objects, judge them, keep what holds (``evograsp data synth``)."""
