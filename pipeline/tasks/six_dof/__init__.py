"""6-DoF grasping with the lateral adapter (thesis 5.2): its report. The adapter
(:mod:`pipeline.adaptive`) and the collision check (:mod:`pipeline.collision_check`) are part
of the shared grasp controller, which every grasping task may run on a 6-DoF cell."""
