/* default_scene.h - the built-in `default` scene: a procedural tree over a ground
 * plane, lit by a rectangular area light, effects shadow and AO. */
#ifndef DP_DEFAULT_SCENE_H
#define DP_DEFAULT_SCENE_H

/* The scene description (API.md JSON), about 500k triangles. */
extern const char dp_default_scene_json[];

#endif
