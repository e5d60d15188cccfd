<?xml version="1.0"?>
<!-- Two promp_predictor nodes, one per wrist (two_wrists.launch.py in launch XML):
     /left/promp_predictor and /right/promp_predictor, each with its own pose topic and model,
     both with the parameter file.
     ros2 launch promp_predictor two_wrists.launch.xml right_model:=/path/right.npz -->
<launch>
  <arg name="params_file" default="$(find-pkg-share promp_predictor)/config/params.yaml"
       description="ROS parameter file of both nodes"/>
  <arg name="left_pose_topic" default="/vrpn_mocap/left_wrist/pose"
       description="left wrist poses (geometry_msgs/PoseStamped)"/>
  <arg name="left_model" default=""
       description="model file (.npz) of the left wrist; empty: the demo model"/>
  <arg name="right_pose_topic" default="/vrpn_mocap/right_wrist/pose"
       description="right wrist poses (geometry_msgs/PoseStamped)"/>
  <arg name="right_model" default=""
       description="model file (.npz) of the right wrist; empty: the demo model"/>
  <arg name="use_sim_time" default="false" description="use the /clock topic's time (bag replay)">
    <choice value="true"/>
    <choice value="false"/>
  </arg>

  <node pkg="promp_predictor" exec="node" name="promp_predictor" namespace="left" output="screen">
    <param from="$(var params_file)"/>
    <param name="model_path" value="$(var left_model)" type="str"/>
    <param name="use_sim_time" value="$(var use_sim_time)" type="bool"/>
    <remap from="~/pose" to="$(var left_pose_topic)"/>
  </node>
  <node pkg="promp_predictor" exec="node" name="promp_predictor" namespace="right" output="screen">
    <param from="$(var params_file)"/>
    <param name="model_path" value="$(var right_model)" type="str"/>
    <param name="use_sim_time" value="$(var use_sim_time)" type="bool"/>
    <remap from="~/pose" to="$(var right_pose_topic)"/>
  </node>
</launch>
