# A class id and its name.
uint16 class_id
string class_name
