<?xml version="1.0" encoding="UTF-8" ?>
<!-- The DDS profile of an asim process whose graph spans hosts (scripts/run.sh --network subnet
     or --peer; docs/multihost.md). A reliable reader that missed samples (a cut or thin link, a
     full socket buffer) gets them only after the writer's next heartbeat, and receives nothing
     newer meanwhile: Fast DDS's default of one heartbeat every 3 s held the plans of a rejoined
     mpc back for up to 3 s. Every 100 ms here, the interface's plan_timeout.
     Transports come from FASTDDS_BUILTIN_TRANSPORTS (run.sh sets it: non-blocking sends, so
     that a thin link never holds up a publisher of the control loop). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="asim_network_writer" is_default_profile="true">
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
