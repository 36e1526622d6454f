<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of graph_env when no other is asked for: only the reliable writers' times,
  the transports left to FASTDDS_BUILTIN_TRANSPORTS (UDPv4) on every interface. The same
  data_writer profile as fastdds_localhost_udp.xml's (test_dds_transport holds the two alike).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <!-- Reliable writers announce what they hold every 100 ms, not Fast DDS's 3 s: a datagram
         lost at the end of a writer's traffic (lockstep's every sample: the loop waits for it)
         is resent only after a heartbeat tells the reader it is missing. rmw_fastrtps applies
         ROS QoS over this default and leaves the times alone. -->
    <data_writer profile_name="sealab_reliable_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
