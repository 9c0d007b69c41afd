"""A second out-of-distribution goal set, held out: written on 2026-12-21 by someone who had not seen the clause rules
of `sl3.models.goal_clauses` (written on the built-in set), to measure them once without bias
(docs/experiments/2026-12-22-controller-composes.md). A rule tuned on these goals from now on is no longer measured
blind by them: say so where it is reported.

Same entry format and categories as `sl3.evaluate.ood_goals.OOD_GOAL_ENTRIES` (checked by
`sl3.evaluate.ood.load_goals`), 48 goals: novel order 8, novel combination 8, novel object 6, absent object 5,
novel verb 8, longer 7, shorter 4, seen task 2 (no impossible goals). No goal text equals (after
`normalise_goal`) a goal of ALFRED's train or valid_seen, or a goal of the built-in set.
"""

from __future__ import annotations

from typing import Any

OOD_HELDOUT_ENTRIES: tuple[dict[str, Any], ...] = (
    # ---------------------------------------------------------------------------------------------- novel order
    {"goal": "Put a bowl on the countertop and then wash it in the sink.", "category": "novel order",
     "requires": ["PutObject(Bowl, CounterTop)", "CleanObject(Bowl)"]},
    {"goal": "Place the mug in the coffee machine, then chill it.", "category": "novel order",
     "requires": ["PutObject(Mug, CoffeeMachine)", "CoolObject(Mug)"]},
    {"goal": "Once the lettuce is rinsed, cut it up.", "category": "novel order",
     "requires": ["CleanObject(Lettuce)", "SliceObject(Lettuce)"]},
    {"goal": "Switch on the floor lamp first, and only then pick up the pillow.", "category": "novel order",
     "requires": ["ToggleObject(FloorLamp)", "PickupObject(Pillow)"]},
    {"goal": "After heating the bread in the microwave, cut it.", "category": "novel order",
     "requires": ["HeatObject(Bread)", "SliceObject(Bread)"]},
    {"goal": "Leave a tomato on the dining table, then slice it there.", "category": "novel order",
     "requires": ["PutObject(Tomato, DiningTable)", "SliceObject(Tomato)"]},
    {"goal": "Set a pot on the stove, then put a potato in it.", "category": "novel order",
     "requires": ["PutObject(Pot, StoveBurner)", "PutObject(Potato, Pot)"]},
    {"goal": "Drop an egg into a pan before warming it in the microwave.", "category": "novel order",
     "requires": ["PutObject(Egg, Pan)", "HeatObject(Egg)"]},
    # ---------------------------------------------------------------------------------------- novel combination
    {"goal": "Cool a plate, then wash it.", "category": "novel combination",
     "requires": ["CoolObject(Plate)", "CleanObject(Plate)"]},
    {"goal": "Rinse the bowl and examine it under the desk lamp.", "category": "novel combination",
     "requires": ["CleanObject(Bowl)", "ToggleObject(DeskLamp)"]},
    {"goal": "Put the key chain in the safe and the laptop on the bed.", "category": "novel combination",
     "requires": [["PutObject(KeyChain, Safe)", "PutObject(Laptop, Bed)"]]},
    {"goal": "Slice a loaf of bread and heat a potato.", "category": "novel combination",
     "requires": [["SliceObject(Bread)", "HeatObject(Potato)"]]},
    {"goal": "Wash a spatula, put it in a pan, and leave the pan on the counter.", "category": "novel combination",
     "requires": ["CleanObject(Spatula)", "PutObject(Spatula, Pan)", "PutObject(Pan, CounterTop)"]},
    {"goal": "Heat an egg and cool an apple, then put both on the dining table.", "category": "novel combination",
     "requires": [["HeatObject(Egg)", "CoolObject(Apple)"],
                  ["PutObject(Egg, DiningTable)", "PutObject(Apple, DiningTable)"]]},
    {"goal": "Turn on the desk lamp and put a pencil in the mug.", "category": "novel combination",
     "requires": [["ToggleObject(DeskLamp)", "PutObject(Pencil, Mug)"]]},
    {"goal": "Cut a potato, then wash the knife.", "category": "novel combination",
     "requires": ["SliceObject(Potato)", "CleanObject(Knife)"]},
    # --------------------------------------------------------------------------------------------- novel object
    {"goal": "Put the cloth in the laundry hamper.", "category": "novel object",
     "requires": ["PutObject(Cloth, LaundryHamper)"]},
    {"goal": "Hang a hand towel on the hand towel holder.", "category": "novel object",
     "requires": ["PutObject(HandTowel, HandTowelHolder)"]},
    {"goal": "Set a tissue box on the TV stand.", "category": "novel object",
     "requires": ["PutObject(TissueBox, TVStand)"]},
    {"goal": "Look at a kettle under the floor lamp.", "category": "novel object",
     "requires": [["PickupObject(Kettle)", "ToggleObject(FloorLamp)"]]},
    {"goal": "Drop a CD into a box, then leave the box on the sofa.", "category": "novel object",
     "requires": ["PutObject(CD, Box)", "PutObject(Box, Sofa)"]},
    {"goal": "Lay a pillow on the bed.", "category": "novel object", "requires": ["PutObject(Pillow, Bed)"]},
    # -------------------------------------------------------------------------------------------- absent object
    {"goal": "Put a heated orange on the side table.", "category": "absent object",
     "requires": ["HeatObject(any)", "PutObject(any, SideTable)"]},
    {"goal": "Chill a slice of pear.", "category": "absent object",
     "requires": ["SliceObject(any)", "CoolObject(any)"]},
    {"goal": "Read the magazine by the light of the desk lamp.", "category": "absent object",
     "requires": [["PickupObject(any)", "ToggleObject(DeskLamp)"]]},
    {"goal": "Put a wallet in the safe.", "category": "absent object", "requires": ["PutObject(any, Safe)"]},
    {"goal": "Rinse a peach and leave it in a bowl.", "category": "absent object",
     "requires": ["CleanObject(any)", "PutObject(any, Bowl)"]},
    # ----------------------------------------------------------------------------------------------- novel verb
    {"goal": "Cleanse a ladle and leave it in a drawer.", "category": "novel verb",
     "requires": ["CleanObject(Ladle)", "PutObject(Ladle, Drawer)"]},
    {"goal": "Halve a tomato and set one half in a bowl.", "category": "novel verb",
     "requires": ["SliceObject(Tomato)", "PutObject(Tomato, Bowl)"]},
    {"goal": "Zap the plate in the microwave, then put it in a cabinet.", "category": "novel verb",
     "requires": ["HeatObject(Plate)", "PutObject(Plate, Cabinet)"]},
    {"goal": "Disinfect the butter knife.", "category": "novel verb", "requires": ["CleanObject(ButterKnife)"]},
    {"goal": "Shelve a candle.", "category": "novel verb", "requires": ["PutObject(Candle, Shelf)"]},
    {"goal": "Roast a tomato in the microwave and dump it in the trash.", "category": "novel verb",
     "requires": ["HeatObject(Tomato)", "PutObject(Tomato, GarbageCan)"]},
    {"goal": "Quarter an apple and keep a piece in the fridge.", "category": "novel verb",
     "requires": ["SliceObject(Apple)", "PutObject(Apple, Fridge)"]},
    {"goal": "Power on the floor lamp and study the laptop by its light.", "category": "novel verb",
     "requires": [["PickupObject(Laptop)", "ToggleObject(FloorLamp)"]]},
    # --------------------------------------------------------------------------------------------------- longer
    {"goal": "Rinse a pan and set it on the stove, then slice a tomato and put a slice in the pan.",
     "category": "longer",
     "requires": ["CleanObject(Pan)", "PutObject(Pan, StoveBurner)", "SliceObject(Tomato)", "PutObject(Tomato, Pan)"]},
    {"goal": "Heat a mug, drop a spoon into it, and set the mug on the desk.", "category": "longer",
     "requires": ["HeatObject(Mug)", "PutObject(Spoon, Mug)", "PutObject(Mug, Desk)"]},
    {"goal": "Put a pen and a pencil in a mug, then put the mug on the shelf.", "category": "longer",
     "requires": [["PutObject(Pen, Mug)", "PutObject(Pencil, Mug)"], "PutObject(Mug, Shelf)"]},
    {"goal": "Slice an apple, put one slice in the fridge and another on a plate.", "category": "longer",
     "requires": ["SliceObject(Apple)", ["PutObject(Apple, Fridge)", "PutObject(Apple, Plate)"]]},
    {"goal": "With the floor lamp on, look at the remote control, then leave it on the sofa.", "category": "longer",
     "requires": [["PickupObject(RemoteControl)", "ToggleObject(FloorLamp)"], "PutObject(RemoteControl, Sofa)"]},
    {"goal": "Wash a cup, chill it, then heat it, put a spoon in it and leave it on the counter.", "category": "longer",
     "requires": ["CleanObject(Cup)", "CoolObject(Cup)", "HeatObject(Cup)", "PutObject(Spoon, Cup)",
                  "PutObject(Cup, CounterTop)"]},
    {"goal": "Put the credit card, the key chain and the watch in the box, and carry the box to the dresser.",
     "category": "longer",
     "requires": [["PutObject(CreditCard, Box)", "PutObject(KeyChain, Box)", "PutObject(Watch, Box)"],
                  "PutObject(Box, Dresser)"]},
    # -------------------------------------------------------------------------------------------------- shorter
    {"goal": "Rinse the ladle.", "category": "shorter", "requires": ["CleanObject(Ladle)"]},
    {"goal": "Cool a pot.", "category": "shorter", "requires": ["CoolObject(Pot)"]},
    {"goal": "Pick up a basketball.", "category": "shorter", "requires": ["PickupObject(BasketBall)"]},
    {"goal": "Warm up a slice of bread.", "category": "shorter", "requires": ["SliceObject(Bread)", "HeatObject(Bread)"]},
    # ----------------------------------------------------------------------------------------------- seen task
    {"goal": "Carry a pillow over to the couch and leave it there.", "category": "seen task",
     "requires": ["PutObject(Pillow, Sofa)"]},
    {"goal": "Get a rinsed soap bar and set it down in the bathtub.", "category": "seen task",
     "requires": ["CleanObject(SoapBar)", "PutObject(SoapBar, BathtubBasin)"]},
)
