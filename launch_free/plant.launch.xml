<?xml version="1.0" encoding="UTF-8"?>
<!--
  The plant alone, for your own controller: any free-rotor configuration of config/, with the
  built-in controllers switched off as you choose.
    ros2 launch launch_free/plant.launch.xml config:=config/twin_case4.toml external:=attitude
-->
<launch>
  <arg name="config" default="$(dirname)/../config/twin_case2.toml" description="free-rotor configuration ([[body]] tables)"/>
  <arg name="mode" default="realtime" description="lockstep or realtime"/>
  <arg name="rate" default="1000" description="control rate, Hz"/>
  <arg name="duration" default="inf" description="simulated time, s (inf: until stopped)"/>
  <arg name="namespace" default="/" description="namespace of the plant's topics"/>
  <arg name="external" default="attitude" description="controller taken over ROS 2: attitude, a damper's name, or all"/>
  <arg name="state_qos" default="reliable" description="reliable or sensor-data"/>
  <arg name="out" default="out/ros/plant" description="folder for trajectory.csv and summary.json"/>
  <executable name="freerotor_plant" output="screen"
    cmd="freerotor ros $(var config) --mode $(var mode) --rate $(var rate) --duration $(var duration) --namespace $(var namespace) --external $(var external) --state-qos $(var state_qos) --out $(var out)"/>
</launch>
