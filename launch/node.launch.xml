<?xml version="1.0"?>
<!-- One promp_predictor node with the package's parameter file (node.launch.py in launch XML):
     ros2 launch promp_predictor node.launch.xml pose_topic:=/vrpn_mocap/wrist/pose
     model_path and use_sim_time are given to the node after the parameter file, so they win
     over the file's values. -->
<launch>
  <arg name="params_file" default="$(find-pkg-share promp_predictor)/config/params.yaml"
       description="ROS parameter file of the node"/>
  <arg name="pose_topic" default="/vrpn_mocap/wrist/pose"
       description="wrist poses (geometry_msgs/PoseStamped)"/>
  <arg name="model_path" default="" description="model file (.npz); empty: the demo model"/>
  <arg name="namespace" default="" description="namespace of the node"/>
  <arg name="use_sim_time" default="false" description="use the /clock topic's time (bag replay)">
    <choice value="true"/>
    <choice value="false"/>
  </arg>

  <node pkg="promp_predictor" exec="node" name="promp_predictor" namespace="$(var namespace)"
        output="screen">
    <param from="$(var params_file)"/>
    <param name="model_path" value="$(var model_path)" type="str"/>
    <param name="use_sim_time" value="$(var use_sim_time)" type="bool"/>
    <remap from="~/pose" to="$(var pose_topic)"/>
  </node>
</launch>
