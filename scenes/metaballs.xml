<?xml version="1.0"?>
<!-- Metaballs: a smooth union (smoothness 0.04) of 160 spheres traced as data with a hierarchy
     over the children (mitsdf.shapes.composite_tree); written by
     python -m mitsdf_studies.metaballs_bench --xml scenes/metaballs.xml -->
<scene version="3.0.0">
    <default name="width" value="480"/>
    <default name="height" value="270"/>
    <default name="spp" value="16"/>
    <default name="time" value="0"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0"/>
    <default name="look_y" value="0.2"/>
    <include filename="include/stage.xml"/>
    <bsdf type="phong" id="m0"><rgb name="diffuse_reflectance" value="0.8, 0.35, 0.2"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="60"/></bsdf>
    <bsdf type="phong" id="m1"><rgb name="diffuse_reflectance" value="0.2, 0.45, 0.8"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="60"/></bsdf>
    <shape type="sdf_union" id="metaballs">
        <float name="smoothness" value="0.04"/>
        <shape type="sdf_sphere"><point name="center" value="-0.3769, -0.1010, -0.8808"/><float name="radius" value="0.1328"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3434, -0.1211, -0.8199"/><float name="radius" value="0.1233"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6397, -0.1366, -0.5087"/><float name="radius" value="0.1560"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2473, -0.0611, -0.7151"/><float name="radius" value="0.1417"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0639, 0.0443, -0.7392"/><float name="radius" value="0.1175"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6995, -0.6101, -0.1345"/><float name="radius" value="0.1679"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2150, -0.6437, -0.0090"/><float name="radius" value="0.1491"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0071, -0.3651, -0.1632"/><float name="radius" value="0.1419"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.8056, -0.1666, -0.4642"/><float name="radius" value="0.1335"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9226, -0.2552, -0.3711"/><float name="radius" value="0.1244"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7660, -0.2624, -0.2668"/><float name="radius" value="0.1600"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9043, -0.0069, -0.4147"/><float name="radius" value="0.1680"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.8077, -0.0190, -0.2551"/><float name="radius" value="0.1361"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.1085, -0.2591, -0.1308"/><float name="radius" value="0.1441"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.2766, 0.0150, -0.1377"/><float name="radius" value="0.1230"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.5560, -0.0670, -0.4930"/><float name="radius" value="0.1501"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.4070, 0.0281, -0.4248"/><float name="radius" value="0.1697"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6648, -0.0686, -0.3037"/><float name="radius" value="0.1194"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3783, -0.0966, -0.2618"/><float name="radius" value="0.1644"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3984, 0.0254, -0.3324"/><float name="radius" value="0.1677"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0226, -0.5584, -0.6078"/><float name="radius" value="0.1478"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.2494, -0.5070, -0.6180"/><float name="radius" value="0.1354"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.5053, -0.0113, -0.8739"/><float name="radius" value="0.1328"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.2739, -0.3013, -0.5480"/><float name="radius" value="0.1302"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0589, 0.0098, -0.6758"/><float name="radius" value="0.1315"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.3703, -0.6050, -0.3934"/><float name="radius" value="0.1168"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.2928, -0.3572, -0.3385"/><float name="radius" value="0.1293"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.5429, -0.5497, -0.2552"/><float name="radius" value="0.1419"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.1245, -0.5780, -0.0247"/><float name="radius" value="0.1310"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.1383, -0.4729, -0.1312"/><float name="radius" value="0.1706"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0661, -0.4988, -0.1014"/><float name="radius" value="0.1229"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.3690, -0.3692, -0.0401"/><float name="radius" value="0.1616"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.8350, -0.5044, -0.0750"/><float name="radius" value="0.1401"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.8868, -0.4736, -0.0939"/><float name="radius" value="0.1611"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.9270, -0.4509, -0.0272"/><float name="radius" value="0.1239"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.4797, -0.2191, -0.3054"/><float name="radius" value="0.1583"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0437, -0.2044, -0.0729"/><float name="radius" value="0.1340"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.5624, -0.3311, -0.1262"/><float name="radius" value="0.1484"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.5685, 0.0173, -0.1233"/><float name="radius" value="0.1169"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="1.0649, -0.2388, -0.4067"/><float name="radius" value="0.1422"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="1.2255, 0.0180, -0.1663"/><float name="radius" value="0.1196"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7222, 0.1608, -0.6746"/><float name="radius" value="0.1449"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9869, 0.2395, -0.5039"/><float name="radius" value="0.1662"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7490, 0.3960, -0.5602"/><float name="radius" value="0.1720"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0304, 0.1030, -0.6971"/><float name="radius" value="0.1263"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0403, 0.6767, -0.5170"/><float name="radius" value="0.1305"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.0916, 0.0514, -0.3314"/><float name="radius" value="0.1476"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9708, 0.2599, -0.4355"/><float name="radius" value="0.1617"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9137, 0.3059, -0.4282"/><float name="radius" value="0.1578"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7304, 0.1784, -0.0195"/><float name="radius" value="0.1208"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.1980, 0.2678, -0.0029"/><float name="radius" value="0.1274"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7681, 0.3044, -0.2234"/><float name="radius" value="0.1296"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7270, 0.2785, -0.0688"/><float name="radius" value="0.1559"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9547, 0.3638, -0.0454"/><float name="radius" value="0.1245"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6184, 0.0857, -0.4415"/><float name="radius" value="0.1401"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6301, 0.2242, -0.2705"/><float name="radius" value="0.1544"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0385, 0.0799, -0.4832"/><float name="radius" value="0.1581"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0052, 0.2496, -0.4885"/><float name="radius" value="0.1471"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.1908, 0.1387, -0.3417"/><float name="radius" value="0.1221"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6597, 0.4403, -0.4250"/><float name="radius" value="0.1313"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6647, 0.3818, -0.2518"/><float name="radius" value="0.1413"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2080, 0.4452, -0.4065"/><float name="radius" value="0.1305"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.4212, 0.1457, -0.2468"/><float name="radius" value="0.1173"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0949, 0.0585, -0.2373"/><float name="radius" value="0.1619"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2907, 0.2185, -0.0362"/><float name="radius" value="0.1410"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3509, 0.2828, -0.0997"/><float name="radius" value="0.1188"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.8652, 0.5866, -0.1722"/><float name="radius" value="0.1687"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.5439, 0.4577, -0.3879"/><float name="radius" value="0.1276"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.1143, 0.6411, -0.3013"/><float name="radius" value="0.1203"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0389, 0.6653, -0.3911"/><float name="radius" value="0.1648"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2421, 0.7614, -0.3615"/><float name="radius" value="0.1583"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.5485, 0.5561, -0.0702"/><float name="radius" value="0.1340"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.1669, 0.6309, -0.2040"/><float name="radius" value="0.1612"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3035, 0.6774, -0.0764"/><float name="radius" value="0.1680"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3307, 0.7854, -0.0721"/><float name="radius" value="0.1539"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0970, 0.3065, -0.5547"/><float name="radius" value="0.1423"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="1.0123, 0.0704, -0.6358"/><float name="radius" value="0.1190"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0041, 0.6168, -0.6501"/><float name="radius" value="0.1703"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.5863, 0.4769, -0.6167"/><float name="radius" value="0.1193"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.4860, 0.4342, -0.4836"/><float name="radius" value="0.1382"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.2928, 0.1822, -0.1275"/><float name="radius" value="0.1461"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.1958, 0.0607, -0.0483"/><float name="radius" value="0.1295"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.1291, 0.2449, -0.0501"/><float name="radius" value="0.1180"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.3176, 0.4413, -0.2297"/><float name="radius" value="0.1306"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.9528, 0.1226, -0.4650"/><float name="radius" value="0.1530"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="1.1468, 0.2909, -0.0317"/><float name="radius" value="0.1243"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0748, 0.6346, -0.2707"/><float name="radius" value="0.1586"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0379, 0.5331, -0.2218"/><float name="radius" value="0.1267"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.5146, 0.7106, -0.2358"/><float name="radius" value="0.1670"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9588, -0.4362, 0.1339"/><float name="radius" value="0.1249"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9118, -0.3710, 0.1403"/><float name="radius" value="0.1650"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2382, -0.6838, 0.1963"/><float name="radius" value="0.1407"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6194, -0.5058, 0.2223"/><float name="radius" value="0.1488"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.4000, -0.5868, 0.3322"/><float name="radius" value="0.1466"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3833, -0.3503, 0.4695"/><float name="radius" value="0.1572"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2490, -0.4221, 0.4599"/><float name="radius" value="0.1573"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9507, -0.2225, 0.0500"/><float name="radius" value="0.1619"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7643, -0.1974, 0.0992"/><float name="radius" value="0.1333"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.0792, -0.0055, 0.1621"/><float name="radius" value="0.1325"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9247, 0.0003, 0.0316"/><float name="radius" value="0.1723"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9398, -0.3387, 0.2947"/><float name="radius" value="0.1677"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.8737, -0.3330, 0.4143"/><float name="radius" value="0.1549"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.0798, 0.0298, 0.4721"/><float name="radius" value="0.1386"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.5559, -0.2985, 0.4785"/><float name="radius" value="0.1432"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2292, -0.2712, 0.2759"/><float name="radius" value="0.1463"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3493, -0.1799, 0.3564"/><float name="radius" value="0.1505"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3162, -0.3188, 0.4535"/><float name="radius" value="0.1482"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0879, -0.2565, 0.4316"/><float name="radius" value="0.1476"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0028, -0.2417, 0.4740"/><float name="radius" value="0.1231"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.0727, -0.1082, 0.4452"/><float name="radius" value="0.1209"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7294, -0.1940, 0.6251"/><float name="radius" value="0.1582"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.0559, 0.0275, 0.5164"/><float name="radius" value="0.1188"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.0808, 0.0128, 0.6082"/><float name="radius" value="0.1441"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2084, -0.0288, 0.6567"/><float name="radius" value="0.1216"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3919, -0.1954, 0.7743"/><float name="radius" value="0.1411"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.4353, -0.0022, 0.8437"/><float name="radius" value="0.1658"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2813, -0.1377, 0.8002"/><float name="radius" value="0.1302"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.1920, -0.7071, 0.0907"/><float name="radius" value="0.1714"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0436, -0.7019, 0.2163"/><float name="radius" value="0.1659"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0449, -0.7164, 0.2361"/><float name="radius" value="0.1419"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.3716, -0.4342, 0.1663"/><float name="radius" value="0.1478"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.5879, -0.3775, 0.4577"/><float name="radius" value="0.1688"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.3028, -0.1427, 0.1730"/><float name="radius" value="0.1429"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.1384, -0.2738, 0.2872"/><float name="radius" value="0.1223"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.5778, -0.3189, 0.4248"/><float name="radius" value="0.1375"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0954, 0.0491, 0.3116"/><float name="radius" value="0.1614"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.6261, -0.0021, 0.2507"/><float name="radius" value="0.1571"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="1.0372, -0.2585, 0.1911"/><float name="radius" value="0.1474"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.9237, -0.3130, 0.2893"/><float name="radius" value="0.1673"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="1.1729, -0.1628, 0.4427"/><float name="radius" value="0.1353"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.8842, 0.0474, 0.3502"/><float name="radius" value="0.1153"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0847, -0.5182, 0.5773"/><float name="radius" value="0.1238"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.0889, -0.1322, 0.9044"/><float name="radius" value="0.1260"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.8568, -0.2964, 0.5172"/><float name="radius" value="0.1487"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.0835, 0.1261, 0.0163"/><float name="radius" value="0.1211"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.1182, 0.4049, 0.0616"/><float name="radius" value="0.1417"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-1.2025, 0.2036, 0.4295"/><float name="radius" value="0.1225"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9071, 0.0822, 0.3116"/><float name="radius" value="0.1574"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.8578, 0.2114, 0.4841"/><float name="radius" value="0.1191"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6742, 0.2252, 0.2090"/><float name="radius" value="0.1637"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.6059, 0.4423, 0.0972"/><float name="radius" value="0.1410"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.4813, 0.0585, 0.3758"/><float name="radius" value="0.1340"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7784, 0.5846, 0.0932"/><float name="radius" value="0.1248"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.8659, 0.5393, 0.3532"/><float name="radius" value="0.1249"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.9613, 0.4837, 0.3950"/><float name="radius" value="0.1569"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3052, 0.5259, 0.1216"/><float name="radius" value="0.1708"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2020, 0.7735, 0.0125"/><float name="radius" value="0.1521"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.2764, 0.4652, 0.2906"/><float name="radius" value="0.1647"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.3098, 0.6020, 0.2629"/><float name="radius" value="0.1273"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.7301, 0.0759, 0.5785"/><float name="radius" value="0.1186"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="-0.5369, 0.1923, 0.7779"/><float name="radius" value="0.1224"/><ref id="m0"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.4320, 0.2859, 0.3010"/><float name="radius" value="0.1496"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.4163, 0.3030, 0.3506"/><float name="radius" value="0.1381"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.9040, 0.1379, 0.2344"/><float name="radius" value="0.1311"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="1.0052, 0.3822, 0.2335"/><float name="radius" value="0.1227"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.9831, 0.4354, 0.1881"/><float name="radius" value="0.1451"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="1.3120, 0.1735, 0.3019"/><float name="radius" value="0.1157"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="1.0366, 0.4141, 0.4327"/><float name="radius" value="0.1598"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.2272, 0.5324, 0.1908"/><float name="radius" value="0.1383"/><ref id="m1"/></shape>
        <shape type="sdf_sphere"><point name="center" value="0.9002, 0.3449, 0.6519"/><float name="radius" value="0.1363"/><ref id="m1"/></shape>
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.6"/><rgb name="specular_reflectance" value="0.05"/></bsdf>
    </shape>
</scene>
