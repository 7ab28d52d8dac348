<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the SCARA nodes (scara_ros.qos.use_transport_profile sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless it is already set).

  Heartbeat: the contract topics are RELIABLE, KEEP_ALL. When a writer publishes faster than a
  reader drains its transport queue (a composed process publishes ~3 messages per 0.2 ms tick to
  the recorder), samples are dropped on the way and recovered by the reliable protocol, which asks
  for them only when the writer's next heartbeat arrives. Fast DDS's default heartbeat period is
  3 s: a composed all-in-one run that computed 4000 ticks in 0.32 s reached the recorder over 3 s
  (measured, docs/performance.md). With a 10 ms heartbeat the recovery takes a few ms and the
  recorder keeps pace; the heartbeats of the ~20 writers cost nothing measurable (10 / 50 / 100 ms
  measured alike).

  Allocated samples: each writer's and reader's history starts with room for 1024 samples instead
  of Fast DDS's 100, so the bursts of a run (up to 512 messages, scara_bringup.compiled_host) do not
  grow the pools while the run ticks: the first ~1000 ticks of a composed run were half as fast as
  the rest. Measured, fig8 all four composed, 6 runs each, alternating: RTF median 3.0 -> 4.0
  (the spread on this shared VM is wide: 2.3-3.9 and 2.6-5.8); ~20 MB more per process.

  Transports: the same two Fast DDS uses by default (shared memory for processes on this host,
  UDPv4 for the others and for discovery; the discovery range is rmw's, ROS_AUTOMATIC_DISCOVERY_RANGE),
  with a larger shared-memory segment and port queue. Fast DDS's defaults, a 512 KB segment per
  participant and 512 descriptors per reader port, are smaller than one burst of a composed process
  (up to 512 batched messages + one run of the runner: ~1300 messages, ~0.9 MB): when a reader's port
  is full or the writer's segment has no free buffer, the synchronous send fails, the sample goes to
  Fast DDS's asynchronous thread and the reliable protocol (heartbeat, NACK, resend). 2 MB and 4096
  take the largest burst (tests/test_transport_profile.py). Measured (docs/performance.md), all four
  composed, steady state: the recorder's receive thread 41-53 -> 14-23 us per tick, the composed
  process's asynchronous (resend) thread 7.5-8.6 -> 0.3-1.6; 8 MB measured alike. Fast DDS writes
  the whole segment when it creates it, and a killed process leaves it in /dev/shm: the launcher
  removes those (scara_ros.shm), so the size is kept to what a burst needs.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>scara_shm</transport_id>
      <type>SHM</type>
      <segment_size>2097152</segment_size>
      <port_queue_capacity>4096</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>scara_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="scara_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>scara_shm</transport_id>
        <transport_id>scara_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="scara_default_writer" is_default_profile="true">
    <topic>
      <resourceLimitsQos>
        <allocated_samples>1024</allocated_samples>
      </resourceLimitsQos>
    </topic>
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>10000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
  <data_reader profile_name="scara_default_reader" is_default_profile="true">
    <topic>
      <resourceLimitsQos>
        <allocated_samples>1024</allocated_samples>
      </resourceLimitsQos>
    </topic>
  </data_reader>
</profiles>
