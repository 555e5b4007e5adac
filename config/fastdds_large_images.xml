<?xml version="1.0" encoding="UTF-8" ?>
<!-- For camera images on one machine: the default shared-memory segment (512 KB) is smaller than one 640x480 rgb8 image (900 KB), so Fast DDS falls back to fragments that are lost and repaired (measured here: 13 ms per image with reliable QoS, 3 of 4 images lost with best effort); a 32 MB segment carries them whole (3 ms, none lost). Use: export FASTRTPS_DEFAULT_PROFILES_FILE=<this file> for the camera driver and pose_node alike. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large_images</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <maxMessageSize>8388608</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="videopose_large_images" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large_images</transport_id>
        <transport_id>udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
