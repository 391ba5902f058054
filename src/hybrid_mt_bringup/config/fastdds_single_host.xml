<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile for the hybrid machine tool graph on one host.

  Fast DDS announces a new participant a few times and then every few seconds. When the
  processes of a graph start together on a loaded machine, a participant can miss another's
  first announcements; the pair then stays undiscovered until the next periodic announcement,
  seconds later. Measured here (realtime graph, 2 cores): in 3 of 10 starts the splitter's axis
  commands did not reach the card driver for over 3 s. With more initial announcements and a
  1 s announcement period: 0 of 10.

  Used through FASTRTPS_DEFAULT_PROFILES_FILE (tools/env.sh sets it; on a ROS 2 install:
  export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix hybrid_mt_bringup)/share/hybrid_mt_bringup/config/fastdds_single_host.xml).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="hmt_single_host" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>10</count>
              <period><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
