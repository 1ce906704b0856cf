<?xml version="1.0" encoding="UTF-8"?>
<!--
  The spacecraft with a compliant boom (config/spacecraft_boom.toml, an n-body chain) as a
  real-time plant publishing every segment's IMU and odometry; an external attitude controller
  may send wrenches on cmd/wrench.
    ros2 launch launch_free/spacecraft_boom.launch.xml rate:=200
-->
<launch>
  <arg name="config" default="$(dirname)/../config/spacecraft_boom.toml" description="n-body free-rotor configuration"/>
  <arg name="mode" default="realtime" description="lockstep or realtime"/>
  <arg name="rate" default="100" description="publishing and control rate, Hz"/>
  <arg name="duration" default="inf" description="simulated time, s (inf: until stopped)"/>
  <arg name="namespace" default="/spacecraft" description="namespace of the plant's topics"/>
  <arg name="out" default="out/ros/spacecraft_boom" description="folder for trajectory.csv and summary.json"/>
  <executable name="freerotor_plant" output="screen"
    cmd="freerotor ros $(var config) --model semi-linear --mode $(var mode) --rate $(var rate) --duration $(var duration) --namespace $(var namespace) --external attitude --state-qos sensor-data --out $(var out)"/>
</launch>
