<?xml version="1.0"?>
<!--
  The CVT plant (sim_node) and the mock transmission controller (tcu_node), optionally the Rerun logger.
  Jazzy install:  ros2 launch cvt_sim cvt.launch.xml mode:=lockstep scenario:=ratio_step
  pip set-up:     cvt-sim ros up with mode=lockstep scenario=ratio_step   (reads this file and the same parameter file)
  Both read one parameter file (arg "params"), so the two start-up paths cannot drift.
  Every node has on_exit="shutdown": when one ends (a failed start-up, tcu_node's exit_after_scenario) the
  launch ends.  sim_node and tcu_node also get the file's name (params_file) and refuse to start when it is
  missing: launch itself only warns about a <param from> it cannot read.
-->
<launch>
  <arg name="params" default="$(find-pkg-share cvt_sim)/configs/ros/default.yaml"
       description="ROS parameter file of every node (sections /**/sim_node, /**/tcu_node, ...)"/>
  <arg name="namespace" default="cvt" description="namespace of the topics (the contract's names are relative to it)"/>
  <arg name="mode" default="realtime" description="timing mode of the pair: realtime, fast or lockstep"/>
  <arg name="scenario" default="default"
       description="scenario tcu_node plays (shipped name or YAML file; empty: follow cmd/ratio and cmd/torque_demand)"/>
  <arg name="logger" default="false" description="also start rerun_logger (Rerun recordings)"/>
  <arg name="record_dir" default=""
       description="directory of the logger's recordings (cvt_sim_UTC.rrd and its rosbag2 bag cvt_sim_UTC/); empty: $ROS_HOME/cvt_sim, i.e. ~/.ros/cvt_sim"/>
  <arg name="bag" default="true" description="the logger also writes a rosbag2 bag (MCAP) beside the recording"/>

  <!-- With the logger, the plant's output writers keep 2000 samples (2 s at 1 kHz) instead of the contract's
       10, so a reliable reader that lags (a loaded machine) catches up and loses nothing.  The plant starts
       its run when tcu_node (and the logger) subscribe to its status: DDS matches them seconds apart on a
       loaded machine, and a recording or a controller that joined late would miss the run's start. -->
  <node pkg="cvt_sim" exec="sim_node" name="sim_node" namespace="$(var namespace)" output="screen"
        unless="$(var logger)" on_exit="shutdown">
    <param from="$(var params)"/>
    <param name="params_file" value="$(var params)"/>
    <param name="mode" value="$(var mode)"/>
    <param name="wait_for_subscribers" value="1"/>
  </node>
  <node pkg="cvt_sim" exec="sim_node" name="sim_node" namespace="$(var namespace)" output="screen"
        if="$(var logger)" on_exit="shutdown">
    <param from="$(var params)"/>
    <param name="params_file" value="$(var params)"/>
    <param name="mode" value="$(var mode)"/>
    <param name="qos_depth" value="2000"/>
    <param name="wait_for_subscribers" value="2"/>
  </node>

  <node pkg="cvt_sim" exec="tcu_node" name="tcu_node" namespace="$(var namespace)" output="screen"
        on_exit="shutdown">
    <param from="$(var params)"/>
    <param name="params_file" value="$(var params)"/>
    <param name="mode" value="$(var mode)"/>
    <param name="scenario" value="$(var scenario)"/>
  </node>

  <node pkg="cvt_sim" exec="rerun_logger" name="rerun_logger" namespace="$(var namespace)" output="screen"
        if="$(var logger)" on_exit="shutdown">
    <param from="$(var params)"/>
    <param name="record_dir" value="$(var record_dir)"/>
    <param name="bag" value="$(var bag)"/>
  </node>
</launch>
