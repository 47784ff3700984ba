// Proves that lcm-spy, given our types jar, decodes what the C nodes publish.
// Looks every message up by fingerprint in lcm-spy's own type database
// (lcm.spy.LCMTypeDatabase, which scans the classpath as lcm-spy does), decodes it
// with the class found, and checks field values against independent expectations:
// sensor t_s = k T; reference r_i(t) = 20 um + 100 um (1 - cos 2 pi (t + i OFFSET_S))
// (the demo's sine, written out here, channel i OFFSET_S ahead); command voltages
// within 0..150 V; N channels in every sensor sample, command and reference, the
// slots from N on 0.
// Usage: java -cp lcm.jar:pea_types.jar:. SpyDecodeCheck URL TIMEOUT_S [T_S [N OFFSET_S]]
import java.io.IOException;
import java.util.Map;
import java.util.TreeMap;

import lcm.lcm.LCM;
import lcm.lcm.LCMDataInputStream;
import lcm.lcm.LCMSubscriber;
import lcm.spy.LCMTypeDatabase;

public class SpyDecodeCheck implements LCMSubscriber {
    static double T_S = 1e-4; /* the run's sample period [s]: args[2], default 1e-4 */
    static int N = 1;            /* the run's channels: args[3], default 1 */
    static double OFFSET_S = 0;  /* [controller] channel_time_offset_s: args[4] */
    final LCMTypeDatabase types = new LCMTypeDatabase();
    final Map<String, Integer> decoded = new TreeMap<>();
    int failures = 0, unknown = 0, sensors = 0, references = 0, commands = 0;
    volatile boolean finished = false;

    void fail(String what) {
        if (failures++ < 10)
            System.out.println("FAIL " + what);
    }

    public synchronized void messageReceived(LCM lcm, String channel, LCMDataInputStream ins) {
        if (!channel.startsWith("PEA_"))
            return; // LCM's own self-test messages and other traffic
        try {
            byte[] data = new byte[ins.available()];
            ins.readFully(data);
            long fingerprint = new LCMDataInputStream(data).readLong();
            Class<?> cls = types.getClassByFingerprint(fingerprint);
            if (cls == null) {
                unknown++;
                fail("no class for fingerprint of " + channel);
                return;
            }
            Object msg = cls.getConstructor(java.io.DataInput.class).newInstance(new LCMDataInputStream(data));
            decoded.merge(cls.getName(), 1, Integer::sum);
            if (msg instanceof pea.sensor_t) {
                pea.sensor_t s = (pea.sensor_t) msg;
                sensors++;
                if (Math.abs(s.t_s - s.sample_index * T_S) > 1e-12)
                    fail("sensor " + s.sample_index + ": t_s " + s.t_s);
                if (s.n_positions != N || s.position_m.length != 8)
                    fail("sensor " + s.sample_index + ": " + s.n_positions + " positions of " + s.position_m.length);
                for (int i = N; i < s.position_m.length; i++)
                    if (s.position_m[i] != 0)
                        fail("sensor " + s.sample_index + ": unused slot " + i + " = " + s.position_m[i]);
            } else if (msg instanceof pea.reference_t) {
                pea.reference_t r = (pea.reference_t) msg;
                references++;
                if (r.n_positions != N)
                    fail("reference " + r.sample_index + ": " + r.n_positions + " positions");
                for (int i = 0; i < N; i++) {
                    double t = r.sample_index * T_S + i * OFFSET_S;
                    double expected = 20e-6 + 100e-6 * (1 - Math.cos(2 * Math.PI * t));
                    if (Math.abs(r.position_m[i] - expected) > 1e-15)
                        fail("reference " + r.sample_index + " channel " + i + ": " + r.position_m[i] + " expected "
                             + expected);
                }
            } else if (msg instanceof pea.command_t) {
                pea.command_t c = (pea.command_t) msg;
                commands++;
                if (c.n_voltages != N || !c.enable)
                    fail("command " + c.sample_index + ": " + c.n_voltages + " voltages, enable " + c.enable);
                for (int i = 0; i < c.voltage_V.length; i++)
                    if (i < N ? !(c.voltage_V[i] >= 0 && c.voltage_V[i] <= 150) : c.voltage_V[i] != 0)
                        fail("command " + c.sample_index + " channel " + i + ": " + c.voltage_V[i] + " V");
            } else if (msg instanceof pea.heartbeat_t) {
                pea.heartbeat_t h = (pea.heartbeat_t) msg;
                if (h.node.equals("plant_sim") && h.state == 3)
                    finished = true;
            }
        } catch (IOException | ReflectiveOperationException e) {
            fail(channel + ": " + e);
        }
    }

    public static void main(String[] args) throws Exception {
        if (args.length > 2)
            T_S = Double.parseDouble(args[2]);
        if (args.length > 4) {
            N = Integer.parseInt(args[3]);
            OFFSET_S = Double.parseDouble(args[4]);
        }
        SpyDecodeCheck check = new SpyDecodeCheck();
        LCM lcm = new LCM(args[0]);
        lcm.subscribe(".*", check);
        System.out.println("ready");
        System.out.flush();
        long deadline = System.currentTimeMillis() + (long) (Double.parseDouble(args[1]) * 1000);
        while (!check.finished && System.currentTimeMillis() < deadline)
            Thread.sleep(50);
        Thread.sleep(300);
        lcm.close();
        synchronized (check) {
            System.out.println("decoded by lcm-spy's type database: " + check.decoded);
            if (!check.finished)
                check.fail("plant_sim never reported the end of its run");
            if (check.sensors < 100 || check.references < 100 || check.commands < 100)
                check.fail("too few messages: " + check.sensors + " sensor, " + check.references
                           + " reference, " + check.commands + " command");
            System.out.println(check.failures == 0 ? "1 passed, 0 failed" : "0 passed, 1 failed");
            System.exit(check.failures == 0 ? 0 : 1);
        }
    }
}
