<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the SCARA nodes (scara_ros.qos.use_transport_profile sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless it is already set).

  Why: the contract topics are RELIABLE, KEEP_ALL. When a writer publishes faster than a reader
  drains its transport queue (a composed process publishes ~3 messages per 0.2 ms tick to the
  recorder), samples are dropped on the way and recovered by the reliable protocol, which asks for
  them only when the writer's next heartbeat arrives. Fast DDS's default heartbeat period is 3 s:
  a composed all-in-one run that computed 4000 ticks in 0.32 s reached the recorder over 3 s
  (measured, docs/performance.md). With a 10 ms heartbeat the recovery takes a few ms and the
  recorder keeps pace; the heartbeats of the ~20 writers cost nothing measurable.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="scara_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>10000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
