"""Library code of training and evaluation (the command-line tools in ``stgnit_ros/tools`` call it)."""
