# A class and its score.
string class_id
float64 score
