# Report what Godot 3 made of an imported character, as JSON (tests/test_consumers_godot.py).
#
# Run by the engine itself, headless, in a project whose .glb is already imported:
#
#     godot3-server --path PROJECT --export-pack PRESET OUT.pck   # imports, then exits
#     godot3-server --path PROJECT -s res://godot_check.gd
#
# (`--export-pack` needs an export_presets.cfg naming PRESET; `-e --quit` imports too but the
# editor never exits.)
# It reads res://request.json: {"scene": "res://character.glb", "out": "res://report.json",
# "times": {ANIMATION: [SECONDS, ...]}}, instances the scene, and writes to "out" every
# Skeleton (bone names, parents), every MeshInstance (its skin and skeleton), every
# AnimationPlayer (each animation's length, loop flag and track count) and, for each requested
# time after seek(time, true), the world transform of every bone of the first Skeleton as the
# 3 x 4 rows [R | t] (column vectors).
extends SceneTree


func _find(node, kind, found):
	if node.is_class(kind):
		found.append(node)
	for child in node.get_children():
		_find(child, kind, found)
	return found


func _rows(t):
	var b = t.basis
	return [
		b.x.x, b.y.x, b.z.x, t.origin.x,
		b.x.y, b.y.y, b.z.y, t.origin.y,
		b.x.z, b.y.z, b.z.z, t.origin.z,
	]


func _read_json(path):
	var f = File.new()
	if f.open(path, File.READ) != OK:
		return null
	var text = f.get_as_text()
	f.close()
	return parse_json(text)


func _skeleton_entry(s):
	var names = []
	var parents = []
	for i in range(s.get_bone_count()):
		names.append(s.get_bone_name(i))
		parents.append(s.get_bone_parent(i))
	return {"name": s.name, "bones": names, "parents": parents}


func _mesh_entry(m):
	var skel = m.get_node_or_null(m.skeleton)
	return {
		"name": m.name,
		"skeleton": skel.name if skel != null and skel.is_class("Skeleton") else null,
		"skin": m.skin != null,
		"surfaces": m.mesh.get_surface_count() if m.mesh != null else 0,
	}


func _poses(player, skel, times):
	var poses = {}
	for anim in times:
		poses[anim] = []
		player.play(anim)
		for t in times[anim]:
			player.seek(t, true)
			var world = skel.global_transform
			var bones = []
			for i in range(skel.get_bone_count()):
				bones.append(_rows(world * skel.get_bone_global_pose(i)))
			poses[anim].append({"time": t, "bones": bones})
		player.stop()
	return poses


func _player_entry(player, skel, times):
	var anims = {}
	for a in player.get_animation_list():
		var anim = player.get_animation(a)
		anims[a] = {"length": anim.length, "loop": anim.loop, "tracks": anim.get_track_count()}
	var poses = _poses(player, skel, times) if skel != null else {}
	return {"name": player.name, "animations": anims, "poses": poses}


func _init():
	var request = _read_json("res://request.json")
	var report = {"error": null, "skeletons": [], "meshes": [], "players": []}
	var scene = load(request["scene"]) if request != null else null
	if scene == null:
		report["error"] = "cannot load the request or its scene"
	else:
		var root = scene.instance()
		get_root().add_child(root)
		var skeletons = _find(root, "Skeleton", [])
		var skel = skeletons[0] if skeletons.size() > 0 else null
		for s in skeletons:
			report["skeletons"].append(_skeleton_entry(s))
		for m in _find(root, "MeshInstance", []):
			report["meshes"].append(_mesh_entry(m))
		for p in _find(root, "AnimationPlayer", []):
			report["players"].append(_player_entry(p, skel, request["times"]))
	var out = File.new()
	out.open(request["out"] if request != null else "res://report.json", File.WRITE)
	out.store_string(to_json(report))
	out.close()
	quit()
