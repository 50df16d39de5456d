<?xml version="1.0" encoding="UTF-8" ?>
<!-- The DDS participant of a composed asim process: its readers and writers do not match each
     other, because asim_ros.intra_process delivers between them directly; every other process
     is matched as usual. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="asim_composed" is_default_profile="true">
      <rtps>
        <propertiesPolicy>
          <properties>
            <property>
              <name>fastdds.ignore_local_endpoints</name>
              <value>true</value>
            </property>
          </properties>
        </propertiesPolicy>
      </rtps>
    </participant>
  </profiles>
</dds>
