<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cvt_sim</name>
  <version>0.1.0</version>
  <description>Discrete-element multibody simulator of a chain-type CVT (75 rigid elements, involute or pinned joints, Hertz contact, slip-stick friction).</description>
  <maintainer email="dev@cvt-sim.invalid">cvt_sim developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>cvt_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- Third-party Python imports of the nodes and of the installed CLI, by their rosdep keys (rosdistro's
       rosdep/python.yaml). tests/unit/test_declared_dependencies.py checks that every import is here and in
       setup.py's install_requires. Pinned versions: requirements.txt. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- python3-numba: rosdistro's rule covers Debian and Ubuntu bionic/focal only (noble not yet). -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pandas</exec_depend>
  <!-- No rosdep key upstream for these: "-pip" keys defined in rosdep.yaml beside this file
       (add it as a rosdep source: see its header), installed with pip. -->
  <exec_depend>python3-rerun-sdk-pip</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <exec_depend>python3-threadpoolctl-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-pythonfmu3-pip</exec_depend>
  <exec_depend>python3-fmpy-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
