<?xml version="1.0" encoding="UTF-8" ?>
<!-- The DDS profile of every asim process (scripts/network.sh sets FASTRTPS_DEFAULT_PROFILES_FILE
     to it, on the loopback and across hosts). A reliable reader that missed samples (a busy
     reader, a full socket buffer, a cut or thin link) gets them only after the writer's next
     heartbeat, and receives nothing newer meanwhile: with Fast DDS's default of one heartbeat
     every 3 s the plans of a rejoined mpc were held back for up to 3 s, and a probe taking the
     1 kHz states on a loaded machine got a quarter to three quarters of them. Every 100 ms here,
     the interface's plan_timeout; a writer resends one sample at most every 0.5 s, so that a
     thin link is not filled with the same backlog at every heartbeat.
     Across hosts the transports come from FASTDDS_BUILTIN_TRANSPORTS (network.sh sets it:
     non-blocking sends, so that a thin link never holds up a publisher of the control loop). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="asim_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
        <nackSupressionDuration>
          <sec>0</sec>
          <nanosec>500000000</nanosec>
        </nackSupressionDuration>
      </times>
    </data_writer>
  </profiles>
</dds>
