# Used by catkin_python_setup(); do not run directly (REP 8).
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(packages=[
    "lane_following", "lane_following.ros", "lane_following.cli", "lane_following.detectors",
    "lane_following.control", "lane_following.sim", "lane_following.evaluation"],
    package_dir={"": "src"}))
