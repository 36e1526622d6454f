<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile: discovery and data on this machine only, over UDP on 127.0.0.1, and no
  shared-memory transport. sealab_ros.graph.localhost_only_env points FASTRTPS_DEFAULT_PROFILES_FILE
  here with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, the range with which rmw_fastrtps leaves a
  profile's transports and locators as they are. It does what the LOCALHOST range does (unicast
  locators on 127.0.0.1, no multicast, 127.0.0.1 as the initial peer) without the shared memory
  that the LOCALHOST range adds in Jazzy: see localhost_only_env for why. Its data_writer
  profile is fastdds_writer_times.xml's (test_dds_transport holds the two alike).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>sealab_udp_loopback</transport_id>
        <type>UDPv4</type>
        <!-- initial peers without a port: announce to participant ids 0..31 of the domain, not
             to Fast DDS's default 0..3; there is no multicast on loopback to find the rest, and a
             graph with its recorder, tests' peers and a second (measured-in) graph has ~20 -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="sealab_localhost_udp" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- a unicast metatraffic locator: Fast DDS then adds no multicast one -->
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <!-- no port: every participant port of the domain, as the LOCALHOST range does -->
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <defaultUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </defaultUnicastLocatorList>
        <userTransports>
          <transport_id>sealab_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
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
