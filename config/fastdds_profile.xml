<?xml version="1.0" encoding="UTF-8"?>
<!-- SPDX-License-Identifier: BSD-3-Clause -->
<!--
  Fast DDS (rmw_fastrtps_cpp) participant lease of the planner node (docs/ros.md, "Restarts"):
  after a kill -9 the other processes drop the dead node's endpoints within about 2 s instead of
  Fast DDS's default 20 s. planner_node announces this lease itself (the profile it generates,
  hand_arm_planning/ros/node_runtime.py, DDS_LEASE_DURATION); this file is for a setup that
  sets FASTRTPS_DEFAULT_PROFILES_FILE itself: use it, or copy the discovery_config into that
  profile. Only the lease and its announcement period are set: transports, discovery range
  (ROS_AUTOMATIC_DISCOVERY_RANGE), domain and QoS stay as rmw_fastrtps sets them.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="hand_arm_planning_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>2</sec>
              <nanosec>0</nanosec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
