/* mesh_assert.cpp - turns Assimp's failed internal assertions into a failed
 * import instead of abort().
 *
 * Debian 12's Assimp 5.2.5 is built with ASSIMP_BUILD_DEBUG, so its ai_assert
 * checks are live and their default handler aborts the process: a malformed
 * binary PLY (faces that disagree with their own count) would abort the whole
 * server in TriangulateProcess (the case is kept in
 * tests/fuzz/regressions/mesh/ply_faces_trip_assimp_assert). Defining
 * Assimp::aiAssertViolation here preempts the library's own (it is a default-
 * visibility symbol the library calls through its PLT), and throwing lets
 * Importer::ReadFile's catch report the import as failed with this message. */
#include <stdexcept>
#include <string>

namespace Assimp {
void aiAssertViolation(const char *expr, const char *file, int line);

/* Replaces Assimp's handler: throws std::runtime_error, which Assimp's importer catches. */
void aiAssertViolation(const char *expr, const char *file, int line)
{
    throw std::runtime_error(std::string("Assimp assertion failed: ") + (expr ? expr : "?") + " (" +
                             (file ? file : "?") + ":" + std::to_string(line) + ")");
}
} // namespace Assimp

/* Returns 1; mesh.c calls it so that the linker keeps this object (and the handler). */
extern "C" int mesh_assert_guard(void) { return 1; }
