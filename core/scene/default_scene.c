/* default_scene.c - the JSON of the built-in scene. 250k leaves make 500k leaf
 * triangles; the light sits up and to the side so the canopy casts a soft,
 * mottled shadow on the ground in front of the camera. */
#include "default_scene.h"

const char dp_default_scene_json[] =
    "{\n"
    "  \"name\": \"default\",\n"
    "  \"geometry\": [\n"
    "    {\"procedural\": \"tree\", \"leaves\": 250000, \"seed\": 7, \"opacity\": 0.85, \"height\": 4},\n"
    "    {\"procedural\": \"ground\", \"size\": 20, \"opacity\": 1.0}\n"
    "  ],\n"
    "  \"lights\": [{\"type\": \"rect\", \"corner\": [-3, 9, -1], \"u\": [2, 0, 0], \"v\": [0, 0, 2]}],\n"
    "  \"camera\": {\"eye\": [0, 3, 10], \"look_at\": [0, 2, 0], \"up\": [0, 1, 0], \"fov_deg\": 40},\n"
    "  \"effects\": [\"shadow\", \"ao\"],\n"
    "  \"ao\": {\"distance\": 2.0},\n"
    "  \"prefilter\": {\"basis\": \"cube3\", \"classify\": \"auto\"}\n"
    "}\n";
