<?xml version="1.0"?>
<!-- The managed (lifecycle) promp_predictor node (lifecycle.launch.py in launch XML):
     ros2 launch promp_predictor lifecycle.launch.xml
     With autostart (the node's parameter) it configures and activates itself; with
     autostart:=false it waits unconfigured for a lifecycle manager or
     `ros2 lifecycle set /promp_predictor configure`. Jazzy's launch XML has no lifecycle_node
     tag, so launch starts it as a plain node here: it does not follow the node's lifecycle state
     (lifecycle.launch.py's LifecycleNode does), the node itself is the same. -->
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
  <arg name="autostart" default="true" description="the node configures and activates itself">
    <choice value="true"/>
    <choice value="false"/>
  </arg>

  <node pkg="promp_predictor" exec="lifecycle_node" name="promp_predictor"
        namespace="$(var namespace)" output="screen">
    <param from="$(var params_file)"/>
    <param name="model_path" value="$(var model_path)" type="str"/>
    <param name="use_sim_time" value="$(var use_sim_time)" type="bool"/>
    <param name="autostart" value="$(var autostart)" type="bool"/>
    <remap from="~/pose" to="$(var pose_topic)"/>
  </node>
</launch>
