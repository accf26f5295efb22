/* mesh_guard.h - the checks a mesh file passes before Assimp sees it
 * (mesh_guard.c): Assimp 5.2 trusts PLY headers and binary glTF chunk lengths,
 * so a few hundred hostile bytes can crash it, hang it or ask it for tens of
 * gigabytes (tests/fuzz/regressions/mesh/ holds such files). */
#ifndef DP_MESH_GUARD_H
#define DP_MESH_GUARD_H

#include <stddef.h>
#include <stdint.h>

/* Nonzero, with the reason in why[0..n), if the open file fd of size bytes is
 * a PLY or binary glTF file whose header Assimp must not read. */
int mesh_guard_fd(int fd, uint64_t size, char *why, size_t n);

/* The same for size bytes at d (an upload; d may be NULL when size is 0). */
int mesh_guard_memory(const unsigned char *d, size_t size, char *why, size_t n);

/* Reads n bytes at off of fd (pread, retried); 1 if all of them were there. */
int mesh_pread_all(int fd, uint64_t off, unsigned char *buf, size_t n);

#endif
