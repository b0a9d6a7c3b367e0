#version 460
#extension GL_EXT_ray_tracing : require
// Enumeration rays need no miss work: the payload already holds what any-hit gathered.
void main() {}
