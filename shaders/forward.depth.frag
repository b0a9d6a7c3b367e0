#version 460
// Forward path, depth pre-pass: depth only (no colour attachments).
void main() {}
