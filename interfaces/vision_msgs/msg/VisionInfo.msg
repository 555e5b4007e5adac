# Where a vision pipeline's class database lives.
std_msgs/Header header
string method
string database_location
int32 database_version
