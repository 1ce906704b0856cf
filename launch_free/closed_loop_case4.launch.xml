<?xml version="1.0" encoding="UTF-8"?>
<!--
  Table 2 case 4 at 1000 rad/s (config/closed_loop_case4.toml) as a ROS 2 plant, with its
  attitude controller and active damper run out of process by the example controller.
    ros2 launch launch_free/closed_loop_case4.launch.xml
    ros2 launch launch_free/closed_loop_case4.launch.xml mode:=realtime with_controller:=false
-->
<launch>
  <arg name="config" default="$(dirname)/../config/closed_loop_case4.toml" description="free-rotor configuration with a [control] section"/>
  <arg name="mode" default="lockstep" description="lockstep (waits for each period's commands) or realtime (wall clock, watchdog)"/>
  <arg name="rate" default="1000" description="control rate, Hz"/>
  <arg name="duration" default="2" description="simulated time, s (inf: until stopped)"/>
  <arg name="namespace" default="/" description="namespace of the plant's topics"/>
  <arg name="with_controller" default="true" description="also start the example controller (freerotor-controller)"/>
  <arg name="out" default="out/ros/closed_loop_case4" description="folder for trajectory.csv and summary.json"/>
  <executable name="freerotor_plant" output="screen"
    cmd="freerotor ros $(var config) --mode $(var mode) --rate $(var rate) --duration $(var duration) --namespace $(var namespace) --external all --out $(var out)"/>
  <executable name="freerotor_controller" output="screen" if="$(var with_controller)"
    cmd="freerotor-controller $(var config) --namespace $(var namespace)"/>
</launch>
