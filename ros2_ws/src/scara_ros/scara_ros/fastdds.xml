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
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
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
