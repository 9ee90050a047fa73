"""ament_python package that also installs with pip (``pip install -e ./cvt_msgs_py``).

The ROS 2 message wheels (or a Jazzy install) provide rclpy and the message
packages; they are deliberately not install requirements.
"""
from setuptools import find_packages, setup

PACKAGE = "cvt_msgs_py"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["numpy"],
    zip_safe=False,
    maintainer="cvt_sim developers",
    description="ROS 2 interface contract of cvt_sim: topics, QoS, field layouts, converters",
    license="Apache-2.0",
)
